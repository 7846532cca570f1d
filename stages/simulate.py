"""Stage `simulate`: the synthetic lab -> `paths.sim_raw` (recordings in the real formats) and
`paths.truth` (ground truth), plus `reports/simulate.png` and `reports/simulate.json`.

It replaces those two folders and never writes `paths.raw`, the recordings the perception
stages read: `paths.raw` is `paths.sim_raw` by default, and your own folder once you set it.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from schemas.params.base import PathsParams, SceneParams
from schemas.params.simulate import SimulateParams
from tptraj.io import load_params, write_json
from tptraj.sim.lab import simulate_lab, write_lab
from tptraj.sim.plot import plot_lab


def main() -> None:
    paths = load_params("paths", PathsParams)
    scene = load_params("scene", SceneParams)
    params = load_params("simulate", SimulateParams)
    start = time.perf_counter()
    lab = simulate_lab(params, np.random.default_rng(params.seed), up_axis=scene.up_axis)
    generated = time.perf_counter() - start
    sizes = write_lab(lab, Path(paths.sim_raw), Path(paths.truth))
    total = time.perf_counter() - start
    reports = Path(paths.reports)
    plot_lab(lab, reports / "simulate.png", up_axis=scene.up_axis)
    demos = lab.truth["demos"]
    summary = {
        "n_demos": len(demos),
        "faulty": {str(k): int(v) for k, v in demos.groupby("fault_kind").size().items()},
        "frames_per_task": {
            str(t): {"min": int(g.min()), "median": float(g.median()), "max": int(g.max())}
            for t, g in demos.groupby("task")["n_frames"]
        },
        "bytes": sizes,
        "seconds": {"generate": round(generated, 2), "generate_and_write": round(total, 2)},
    }
    write_json(summary, reports / "simulate.json")
    print(
        f"simulate: {len(demos)} demos in {total:.1f} s "
        f"({generated:.1f} s generating); bytes {sizes}"
    )


if __name__ == "__main__":
    main()
