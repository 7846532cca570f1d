"""Stage align: DTW-align every demo onto its task's reference timeline (thesis §3.3.2).

Reads `${paths.filtered}`; writes `${paths.aligned}` (each task at its reference length)
and `${paths.reports}/align.json` (reference per task, DTW cost and warp statistics per
demo, every dropped demo with its reason).
"""

from __future__ import annotations

from pathlib import Path

from schemas.params.base import PathsParams
from schemas.params.prep import AlignParams
from schemas.prep_reports import AlignReport
from tptraj import io
from tptraj.data import DemoSet
from tptraj.prep.align import align_demos


def main() -> None:
    paths = io.load_params("paths", PathsParams)
    params = io.load_params("align", AlignParams)
    aligned, report = align_demos(DemoSet.read(paths.filtered), params)
    checked = AlignReport.model_validate(report)
    aligned.write(paths.aligned)
    io.write_json(checked.model_dump(mode="json"), Path(paths.reports) / "align.json")
    print(
        f"align: {report['n_aligned']} of {report['n_input']} demos aligned, "
        f"{report['n_dropped']} dropped; references "
        f"{ {t: v['reference'] for t, v in report['tasks'].items()} }"
    )


if __name__ == "__main__":
    main()
