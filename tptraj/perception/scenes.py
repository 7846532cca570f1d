"""New scenes from the stereo camera: the objects' initial poses as the request table that
`python -m tptraj.predict` reads, with no pose typed by hand.

    python -m tptraj.perception.scenes SCENES OUT [--session DIR] [--first-frames N]

SCENES is laid out like a recordings folder (docs/architecture.md §3) without the tracker
exports: `demos.csv` (one row per scene: its name as demo_id, its task, its individuals) and
`<scene>/left.csv, right.csv`, DeepLabCut's output for a short video of the new arrangement
before anyone touches it. The session files (calibration, camera_to_world, templates) are
`--session`, else `SCENES/session`, else the project's (`paths.raw` of ./params.yaml)
`session/`. The DLC files are read and triangulated as the triangulate stage does, and each
object's template fitted per frame as fit_poses does, with the params of ./params.yaml (their
defaults where there is none); with no gripper in view, every frame that fits is used, outliers
dropped. `--first-frames N` uses the first N camera frames only: the start of a demonstration's
video, before the gripper comes near, is a scene too. OUT (.csv or .parquet) gets one
`schemas.requests.SceneRequestRow` per object.

An object whose frames' positions spread more than MOVED_SPREAD_MM (it moved while recorded)
is warned of. Every object that no frame fits is listed (scene, object, frames rejected by
reason), with exit status 1, and nothing is written: a scene without one of its objects is not
the scene the model would be asked about.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from schemas.params.base import PathsParams
from schemas.params.perception import FitPosesParams, TriangulateParams
from schemas.requests import SceneRequestRow
from tptraj import io
from tptraj.cli import positive_int, run_command
from tptraj.perception.dlc import DlcTable
from tptraj.perception.session import (
    Session,
    StereoPair,
    read_session,
    read_stereo_pair,
    scene_row,
    triangulate_demos,
    unlisted_folders,
)

PROG = "python -m tptraj.perception.scenes"
NO_GRIPPER = np.empty((0, 3))  # no tip in view: `initial_pose` uses every frame that fits
# the synthetic lab's untouched scenes spread up to 12.6 mm (median distance of the frames' fits
# from their median, stereo depth noise), its whole recordings, objects carried, up to 187 mm
MOVED_SPREAD_MM = 25.0


class SceneFitError(ValueError):
    """Objects of the requested scenes that no camera frame fits."""


def scene_requests(
    scenes: str | Path,
    lab: Session,
    triangulate: TriangulateParams,
    fit_poses: FitPosesParams,
    first_frames: int | None = None,
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """The SceneRequestRow table (world mm) of every scene of `lab` (`read_session(scenes,
    session folder)`) from its first `first_frames` camera frames (None: all), and per scene the
    triangulation's and each object's fit report. Raises SceneFitError listing every object
    without an accepted fit."""
    pairs = {
        d.demo_id: read_stereo_pair(scenes, d, lab.calibration, triangulate, lab.templates)
        for d in lab.demos
    }
    if first_frames is not None:
        pairs = {scene: first_frames_of(pair, first_frames) for scene, pair in pairs.items()}
    markers, triangulated = triangulate_demos(pairs, lab.calibration, triangulate)
    by_scene = dict(tuple(markers.groupby("demo_id", sort=False)))
    rows, failed, report = [], [], {}
    for scene in lab.demos:
        mk = by_scene.get(scene.demo_id, markers.iloc[:0])
        n_frames = int(mk["frame"].max()) + 1 if len(mk) else 0
        objects = {}
        for inst, otype in scene.individuals.items():
            row, objects[inst] = scene_row(
                mk, scene.demo_id, inst, otype, lab, n_frames, NO_GRIPPER, fit_poses
            )
            if row is None:
                failed.append(
                    f"{Path(scenes) / scene.demo_id}: {inst!r} ({otype}): no frame of "
                    f"{n_frames} fits its template (rejected: {objects[inst]['rejections']})"
                )
            else:
                rows.append({**row, "task": scene.task})
        report[scene.demo_id] = {
            "triangulated": triangulated["demos"][scene.demo_id],
            "objects": objects,
        }
    if failed:
        raise SceneFitError("\n  ".join([f"{len(failed)} object(s) without a pose:", *failed]))
    return pd.DataFrame(rows)[list(SceneRequestRow.model_fields)], report


def first_frames_of(pair: StereoPair, n_frames: int) -> StereoPair:
    """Both views' camera frames before frame `n_frames`: what the videos cut there give, so
    that the triangulation's continuity check of the last frame kept does not see the next one
    (where a hand may already move the object). The counts of DLC entries read as missing
    (`DlcTable.normalised`) stay the whole files'."""

    def cut(view: DlcTable) -> DlcTable:
        keep = view.frames < n_frames
        return replace(
            view, frames=view.frames[keep], xy=view.xy[keep], likelihood=view.likelihood[keep]
        )

    return replace(pair, left=cut(pair.left), right=cut(pair.right))


def moved_objects(report: dict[str, Any], scenes: str | Path) -> list[str]:
    """A warning for each object whose per-frame positions spread more than MOVED_SPREAD_MM:
    it moved while the scene was recorded, so its pose is a blend of where it was."""
    return [
        f"{Path(scenes) / scene}: {inst!r} moved during the recording (its frames' positions "
        f"spread {fit['position_spread_mm']:.0f} mm, expected under {MOVED_SPREAD_MM:g}): record "
        "the scene before anyone touches it, or cut the video there"
        for scene, fits in report.items()
        for inst, fit in fits["objects"].items()
        if fit["position_spread_mm"] > MOVED_SPREAD_MM
    ]


def session_folder(scenes: Path, given: Path | None) -> Path:
    """--session, else `<scenes>/session`, else the project's `<paths.raw>/session`."""
    if given is not None:
        return given
    if (scenes / "session").is_dir():
        return scenes / "session"
    if not Path("params.yaml").is_file():
        raise FileNotFoundError(
            f"{scenes / 'session'}: no session folder (expected the calibration, "
            "camera_to_world and templates: give --session, or run from the project root)"
        )
    return Path(io.load_params("paths", PathsParams).raw) / "session"


def summary(table: pd.DataFrame, report: dict[str, Any]) -> list[str]:
    """One line per scene: each object's frames used and median fit RMS."""
    lines = []
    for scene, rows in table.groupby("demo_id", sort=False):
        fits = report[str(scene)]["objects"]
        objects = ", ".join(
            f"{inst} {fits[inst]['frames_used']} frames (fit RMS {fits[inst]['rms_mm_median']:.1f} "
            "mm)"
            for inst in rows["individual"]
        )
        lines.append(f"scenes: {scene} ({rows['task'].iloc[0]}): {objects}")
    return lines


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("scenes", type=Path, help="demos.csv and <scene>/left.csv, right.csv")
    parser.add_argument("out", type=Path, help="the request table (.csv or .parquet)")
    parser.add_argument("--session", type=Path, help="the session files (see above)")
    parser.add_argument(
        "--first-frames",
        type=positive_int,
        metavar="N",
        help="fit the first N camera frames only (a scene before the gripper comes near)",
    )
    args = parser.parse_args(argv)
    if not args.scenes.is_dir():
        raise FileNotFoundError(
            f"{args.scenes}: scenes folder not found (expected demos.csv and one folder of DLC "
            "files per scene)"
        )
    session = session_folder(args.scenes, args.session)
    lab = read_session(args.scenes, session)
    table, report = scene_requests(
        args.scenes,
        lab,
        io.load_params_or_defaults("triangulate", TriangulateParams),
        io.load_params_or_defaults("fit_poses", FitPosesParams),
        args.first_frames,
    )
    io.write_user_table(table, SceneRequestRow, args.out)
    for line in summary(table, report):
        print(line)
    for warning in moved_objects(report, args.scenes):
        print(f"{PROG}: warning: {warning}", file=sys.stderr)
    unlisted = unlisted_folders(args.scenes, lab.demos)
    if unlisted:
        print(f"scenes: note: not in {args.scenes / 'demos.csv'}, so not read: {unlisted}")
    print(f"scenes: {len(lab.demos)} scene(s), session {session} -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(run_command(PROG, main, sys.argv[1:]))
