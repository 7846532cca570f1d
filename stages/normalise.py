"""Stage normalise: isotropic z-score fitted on the train split (thesis §3.3.4).

Reads `${paths.aligned}`; writes `${paths.normalised}` (positions of trajectories and scenes
of all splits normalised, quaternions untouched) and `${paths.normalised}/stats.json`
(`NormStats`, whose `inverse` gives world mm back).
"""

from __future__ import annotations

from pathlib import Path

from schemas.params.base import PathsParams
from schemas.params.prep import NormaliseParams
from schemas.prep_reports import StatsFile
from tptraj import io
from tptraj.data import DemoSet
from tptraj.prep.normalise import normalise_demos


def main() -> None:
    paths = io.load_params("paths", PathsParams)
    params = io.load_params("normalise", NormaliseParams)
    normalised, stats = normalise_demos(DemoSet.read(paths.aligned), params.fit_on)
    checked = StatsFile.model_validate(stats.to_json())
    normalised.write(paths.normalised)
    io.write_json(checked.model_dump(mode="json"), Path(paths.normalised) / "stats.json")
    print(f"normalise: {len(normalised)} demos, mean {stats.mean} mm, scale {stats.scale:.3f} mm")


if __name__ == "__main__":
    main()
