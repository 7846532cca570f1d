"""Stage augment: the train split plus rotated copies about the vertical (thesis §3.3.3).

Reads `${paths.normalised}` (and its stats.json, to keep the units declared); writes
`${paths.augmented}`: train originals + `augment.copies` copies each (`method: rotation`),
or the train split unchanged (`method: none`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from schemas.params.base import PathsParams, SceneParams
from schemas.params.prep import AugmentParams
from tptraj import io
from tptraj.data import DemoSet, read_stats
from tptraj.prep.augment import augment_demos


def main() -> None:
    paths = io.load_params("paths", PathsParams)
    scene = io.load_params("scene", SceneParams)
    params = io.load_params("augment", AugmentParams)
    stats = read_stats(Path(paths.normalised) / "stats.json")
    demos = DemoSet.read(paths.normalised, stats=stats)
    out = augment_demos(demos, params, scene.up_axis, np.random.default_rng(params.seed))
    out.write(paths.augmented)
    n_orig = int((out.index["source"] != "augment").sum())
    print(f"augment ({params.method}): {n_orig} train demos + {len(out) - n_orig} copies")


if __name__ == "__main__":
    main()
