"""Stage fit_poses: markers + tracker → object initial poses and gripper trajectories.

Reads `${paths.markers}`, `${paths.raw}` (session files, demos.csv, <demo>/gripper.csv or a
LabVIEW .txt log); writes `${paths.demos}/{scenes,trajectories,index}.parquet` (index.split =
"unassigned"; index.source "simulate" when calibration.json's source is the synthetic lab,
else "recording") and `${paths.reports}/perception.json` (per demo and object the frames
used, RMS, rejections by reason; gripper gaps; `flagged` demos for the filter stage).
"""

from __future__ import annotations

from pathlib import Path

from schemas.markers import MarkerRow
from schemas.params.base import PathsParams
from schemas.params.perception import FitPosesParams
from schemas.perception_reports import PerceptionReport
from tptraj import io
from tptraj.data import DemoSet
from tptraj.perception.session import fit_demos, read_demo_tracker, read_session


def main() -> None:
    paths = io.load_params("paths", PathsParams)
    params = io.load_params("fit_poses", FitPosesParams)
    raw = Path(paths.raw)
    session = read_session(raw)
    markers = io.read_table(paths.markers, MarkerRow)
    tracks = {d.demo_id: read_demo_tracker(raw, d, session.tool) for d in session.demos}
    scenes, trajectories, index, report = fit_demos(markers, tracks, session, params)
    checked = PerceptionReport.model_validate(report)
    out = Path(paths.demos)
    # through DemoSet: the rules across the three tables are checked before anything is written
    DemoSet(index, scenes, trajectories).write(out)
    io.write_json(checked.model_dump(mode="json"), Path(paths.reports) / "perception.json")
    print(
        f"fit_poses: {report['n_written']} of {report['n_demos']} demos written, "
        f"{len(report['dropped'])} dropped, {len(report['flagged'])} flagged"
    )


if __name__ == "__main__":
    main()
