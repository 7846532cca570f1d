"""Stage filter: drop invalid demos and assign train/val/test splits (thesis §3.3.1).

Reads `${paths.demos}` and, if present, `${paths.reports}/perception.json` (its `flagged`
demos are dropped); writes `${paths.filtered}` and `${paths.reports}/filter.json` (every
dropped demo with its reason and z-scores; counts per task, reason and split).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from schemas.params.base import PathsParams
from schemas.params.prep import FilterParams
from schemas.prep_reports import FilterReport
from tptraj import io
from tptraj.data import DemoSet
from tptraj.prep.outliers import filter_demos, flagged_from_report


def main() -> None:
    paths = io.load_params("paths", PathsParams)
    params = io.load_params("filter", FilterParams)
    demos = DemoSet.read(paths.demos)
    perception = Path(paths.reports) / "perception.json"
    flagged = flagged_from_report(
        io.read_json(perception) if perception.exists() else None, str(perception)
    )
    kept, report = filter_demos(demos, flagged, params, np.random.default_rng(params.seed))
    checked = FilterReport.model_validate(report)
    kept.write(paths.filtered)
    io.write_json(
        checked.model_dump(mode="json", by_alias=True, exclude_none=True),
        Path(paths.reports) / "filter.json",
    )
    print(
        f"filter: kept {report['n_kept']} of {report['n_input']} demos "
        f"({report['dropped_by_reason']}), splits {report['splits']}"
    )


if __name__ == "__main__":
    main()
