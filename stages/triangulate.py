"""Stage triangulate: DLC 2D detections of both cameras → 3D markers (formats.md §3, method A).

Reads `${paths.raw}` (demos.csv, session/calibration.json + templates.json, <demo>/left.csv +
right.csv or DLC-named files); writes `${paths.markers}` (accepted points only, left-camera mm) and
`${paths.reports}/triangulate.json` (every keypoint counted by outcome, quirks normalised to
missing per view, frames dropped by truncation, DLC individuals pooled into each instance, and
the folders of recordings that demos.csv does not list).
"""

from __future__ import annotations

from pathlib import Path

from schemas.markers import MarkerRow
from schemas.params.base import PathsParams
from schemas.params.perception import TriangulateParams
from schemas.perception_reports import TriangulateReport
from tptraj import io
from tptraj.perception.calibration import read_calibration, read_demos_csv, read_templates
from tptraj.perception.session import (
    read_stereo_pair,
    recordings_folder,
    triangulate_demos,
    unlisted_folders,
)


def main() -> None:
    paths = io.load_params("paths", PathsParams)
    params = io.load_params("triangulate", TriangulateParams)
    raw = recordings_folder(paths.raw)
    calib = read_calibration(raw / "session" / "calibration.json")
    templates = read_templates(raw / "session" / "templates.json")
    demos = read_demos_csv(raw / "demos.csv")
    pairs = {d.demo_id: read_stereo_pair(raw, d, calib, params, templates) for d in demos}
    markers, report = triangulate_demos(pairs, calib, params)
    unlisted = unlisted_folders(raw, demos)
    checked = TriangulateReport.model_validate({**report, "unlisted_folders": unlisted})
    io.write_table(markers, MarkerRow, paths.markers)
    written = checked.model_dump(mode="json", exclude=None if unlisted else {"unlisted_folders"})
    io.write_json(written, Path(paths.reports) / "triangulate.json")
    t = report["totals"]
    print(
        f"triangulate: {len(pairs)} demos, {t['ok']} points accepted of "
        f"{sum(t.values())} keypoint entries; rejected: "
        f"{ {k: v for k, v in t.items() if k != 'ok' and v} }"
    )
    if unlisted:
        print(f"triangulate: not in {raw / 'demos.csv'}, so not read: {unlisted}")


if __name__ == "__main__":
    main()
