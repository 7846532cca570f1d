"""A recording session end to end: read the raw layout (docs/architecture.md §3), triangulate
every demo, fit every object and build the demo artifacts (scenes, trajectories, index).

Readers (`read_session`, `read_stereo_pair`, `read_demo_tracker`) touch files; `triangulate_demos`
and `fit_demos` are pure functions of what they read.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from schemas.params.perception import FitPosesParams, TriangulateParams
from tptraj.geometry import FloatArray
from tptraj.perception.calibration import (
    CalibrationError,
    DemoEntry,
    StereoCalibration,
    read_calibration,
    read_camera_to_world,
    read_demos_csv,
    read_gripper_tool,
    read_templates,
)
from tptraj.perception.dlc import (
    DlcFormatError,
    DlcTable,
    check_image_extent,
    check_stereo_pair,
    find_dlc_file,
    pool_individuals,
    read_dlc_csv,
)
from tptraj.perception.ndi import ToolTrack, read_tracker
from tptraj.perception.poses import (
    FitConfig,
    fill_gaps,
    fit_frames,
    initial_pose,
    observed_markers,
    rejection_counts,
    resample_poses,
    tip_pose,
    tracker_clock,
)
from tptraj.perception.triangulate import TriangulationChecks, markers_frame, triangulate_views

SIM_SOURCE_PREFIX = "tptraj.sim"


@dataclass(frozen=True)
class Session:
    calibration: StereoCalibration
    T_world_cam: FloatArray  # (4, 4)
    templates: dict[str, dict[str, FloatArray]]
    tool: str
    T_tool_tip: FloatArray  # (4, 4)
    demos: list[DemoEntry]

    @property
    def source(self) -> str:
        """index.source: 'simulate' for the synthetic lab's files, else 'recording'."""
        return "simulate" if self.calibration.source.startswith(SIM_SOURCE_PREFIX) else "recording"


def recordings_folder(raw: str | Path) -> Path:
    """`raw` (params `paths.raw`), which must be a folder: else every session file would be
    reported missing in turn."""
    r = Path(raw)
    if not r.is_dir():
        raise FileNotFoundError(
            f"{r}: recordings folder not found (params 'paths.raw': expected a folder with "
            "demos.csv, session/ and one folder per demo, docs/architecture.md §3)"
        )
    return r


def read_session(raw: str | Path, session: str | Path | None = None) -> Session:
    """The session files (`session`, default `<raw>/session`) and demos.csv under `raw`; demos'
    object types must have templates."""
    r = recordings_folder(raw)
    s = r / "session" if session is None else Path(session)
    templates = read_templates(s / "templates.json")
    demos = read_demos_csv(r / "demos.csv")
    for d in demos:
        for inst, otype in d.individuals.items():
            if otype not in templates:
                raise CalibrationError(
                    f"{r / 'demos.csv'}: demo {d.demo_id!r}: individual "
                    f"{inst!r} has type {otype!r}, expected one of the "
                    f"templates {sorted(templates)}"
                )
    tool, T_tool_tip = read_gripper_tool(s / "gripper_tool.json")
    return Session(
        read_calibration(s / "calibration.json"),
        read_camera_to_world(s / "camera_to_world.json"),
        templates,
        tool,
        T_tool_tip,
        demos,
    )


def unlisted_folders(raw: str | Path, demos: list[DemoEntry]) -> list[str]:
    """The folders under `raw`, other than `session/`, that hold a CSV or text file (a demo's
    recordings, by the layout) but that demos.csv does not list: they are not read, which a
    forgotten demos.csv row would otherwise make silent."""
    listed = {d.demo_id for d in demos}
    return sorted(
        folder.name
        for folder in Path(raw).iterdir()
        if folder.is_dir()
        and folder.name != "session"
        and folder.name not in listed
        and any(f.suffix.lower() in (".csv", ".txt") for f in folder.iterdir())
    )


@dataclass(frozen=True)
class StereoPair:
    left: DlcTable
    right: DlcTable
    frames_truncated: int
    pooled: dict[str, list[str]] = field(default_factory=dict)  # instance -> DLC individuals


def individual_pools(
    path: str,
    keys: list[tuple[str, str]],
    demo: DemoEntry,
    templates: dict[str, dict[str, FloatArray]],
) -> dict[str, list[str]]:
    """Which DLC individuals of a file are alternative detections of which listed instance.

    A listed instance's bodyparts must all be markers of its type's template. A DLC individual
    not listed in demos.csv is of type t when its bodyparts are all markers of t's template, t
    one of the demo's types. If t has one listed instance, every such individual
    is pooled into it (with the instance's own columns, if any); with several listed instances the
    assignment is ambiguous and raises. Individuals of no demo type stay unused.
    """
    parts: dict[str, set[str]] = {}
    for ind, part in keys:
        parts.setdefault(ind, set()).add(part)
    types = sorted(set(demo.individuals.values()))
    by_type: dict[str, list[str]] = {}
    for ind in parts:  # file order
        if ind in demo.individuals:
            template = templates[demo.individuals[ind]]
            unknown = sorted(parts[ind] - template.keys())
            if unknown:  # caught here, where the file can be named, not in fit_poses
                raise DlcFormatError(
                    f"{path}: bodyparts header row: individual {ind!r} (type "
                    f"{demo.individuals[ind]!r} in demos.csv) has bodypart {unknown[0]!r}, "
                    f"expected markers of its template: one of {sorted(template)}"
                )
            continue
        fits = [t for t in types if parts[ind] <= templates[t].keys()]
        if len(fits) > 1:
            raise DlcFormatError(
                f"{path}: individual {ind!r} (not in demos.csv, demo {demo.demo_id!r}): its "
                f"bodyparts {sorted(parts[ind])} are markers of several object types {fits}; "
                "expected exactly one: name the DLC individual after an instance in demos.csv"
            )
        if fits:
            by_type.setdefault(fits[0], []).append(ind)
    pools = {}
    for otype, extra in sorted(by_type.items()):
        listed = [i for i, t in demo.individuals.items() if t == otype]
        if len(listed) > 1:
            raise DlcFormatError(
                f"{path}: DLC individuals {extra} (not in demos.csv) have the markers of type "
                f"{otype!r}, of which demo {demo.demo_id!r} lists {len(listed)} instances "
                f"{listed}: cannot tell which instance they detect; expected one listed "
                "instance per type, or DLC individuals named after the instances"
            )
        pools[listed[0]] = ([listed[0]] if listed[0] in parts else []) + extra
    return pools


def read_stereo_pair(
    raw: str | Path,
    demo: DemoEntry,
    calib: StereoCalibration,
    params: TriangulateParams,
    templates: dict[str, dict[str, FloatArray]] | None = None,
) -> StereoPair:
    """Both DLC files of a demo, checked against each other, the image size and demos.csv, with
    unlisted individuals pooled into instances (`individual_pools`). templates: the session's,
    or None to read `<raw>/session/templates.json`."""
    d = Path(raw) / demo.demo_id
    size = (calib.image_width, calib.image_height)
    left = read_dlc_csv(find_dlc_file(d, "left", params.dlc_output), params.pcutoff, size)
    right = read_dlc_csv(find_dlc_file(d, "right", params.dlc_output), params.pcutoff, size)
    left, right, dropped = check_stereo_pair(left, right, params.allow_truncate)
    check_image_extent(left, right, size)
    if templates is None:
        templates = read_templates(Path(raw) / "session" / "templates.json")
    pools = individual_pools(left.path, left.keys, demo, templates)
    left, right = pool_individuals(left, pools), pool_individuals(right, pools)
    present = {k[0] for k in left.keys}
    for inst in demo.individuals:
        if inst not in present:
            raise DlcFormatError(
                f"{left.path}: individual {inst!r} of demos.csv (demo "
                f"{demo.demo_id!r}) is not in the DLC file (individuals "
                f"{sorted(present)})"
            )
    return StereoPair(left, right, dropped, pools)


def triangulate_demos(
    pairs: dict[str, StereoPair], calib: StereoCalibration, params: TriangulateParams
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """MarkerRow table of every demo and the report (per demo: points by status reason, DLC
    entries normalised to missing per view, frames dropped by truncation, DLC individuals
    pooled into each instance)."""
    checks = TriangulationChecks(
        params.max_epipolar_px,
        params.max_reproj_px,
        params.min_depth_mm,
        params.max_depth_mm,
        params.max_jump_mm,
        params.continuity_frames,
    )
    tables, per_demo = [], {}
    totals: dict[str, int] = {}
    for demo_id, pair in pairs.items():
        tri = triangulate_views(calib, pair.left, pair.right, checks)
        tables.append(markers_frame(demo_id, pair.left.frames, pair.left.keys, tri))
        counts = tri.counts()
        ok = tri.status == 0
        per_demo[demo_id] = {
            "frames": len(pair.left.frames),
            "frames_truncated": pair.frames_truncated,
            "files": {"left": Path(pair.left.path).name, "right": Path(pair.right.path).name},
            "points": counts,
            "points_by_individual": {
                ind: tri.counts(np.array([k[0] == ind for k in pair.left.keys]))
                for ind in dict.fromkeys(k[0] for k in pair.left.keys)
            },
            "normalised_missing": {"left": pair.left.normalised, "right": pair.right.normalised},
            "reproj_px_median": float(np.median(tri.reproj_px[ok])) if ok.any() else None,
            "pooled_individuals": pair.pooled,
        }
        for k, v in counts.items():
            totals[k] = totals.get(k, 0) + v
    report = {"demos": per_demo, "totals": totals, "params": params.model_dump()}
    return pd.concat(tables, ignore_index=True), report


def read_demo_tracker(raw: str | Path, demo: DemoEntry, tool: str) -> ToolTrack:
    """`<demo>/gripper.csv` (NDI Track or CAPI-sample CSV), else the demo's one LabVIEW `.txt`
    log."""
    d = Path(raw) / demo.demo_id
    path = d / "gripper.csv"
    if not path.exists():
        logs = sorted(d.glob("*.txt"))
        if len(logs) != 1:
            raise FileNotFoundError(
                f"{d}: expected gripper.csv or one LabVIEW .txt log, found {[p.name for p in logs]}"
            )
        path = logs[0]
    return read_tracker(path, tool)


def on_camera_frames(track: ToolTrack, params: FitPosesParams) -> tuple[ToolTrack, dict[str, Any]]:
    """The track with one entry per camera frame (`poses.tracker_clock` decides how), and the
    clock's report."""
    at, clock = tracker_clock(
        track.time, params.rate_hz, params.tracker_clock, params.clock_tolerance_frames, track.path
    )
    if at is None:
        return track, clock
    start = track.time[0]
    p, q, valid = resample_poses(track.time - start, track.p, track.q, track.valid, at)
    frames = np.arange(len(at), dtype=np.int64)
    unknown = np.full(len(at), np.nan)
    return (
        replace(track, frame=frames, time=start + at, p=p, q=q, valid=valid, error=unknown),
        clock,
    )


def fit_demos(
    markers: pd.DataFrame, tracks: dict[str, ToolTrack], session: Session, params: FitPosesParams
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame, dict[str, Any]]:
    """(scenes, trajectories, index, report) for every demo of the session.

    A demo without a valid tracker row, or with an object that has no accepted fit, is
    dropped (listed in report['dropped']); a demo with a tracker gap longer than
    max_gap_frames is kept and listed in report['flagged'] for the filter stage.
    """
    scenes, trajs, index = [], [], []
    per_demo: dict[str, Any] = {}
    flagged, dropped = [], []
    by_demo = dict(tuple(markers.groupby("demo_id", sort=False)))
    for demo in session.demos:
        did = demo.demo_id
        rep: dict[str, Any] = {"objects": {}}
        per_demo[did] = rep
        logged = tracks[did]  # one entry per tracker row, as the file has them
        rep["gripper"] = {
            "rows": len(logged.valid),
            "valid_rows": int(logged.valid.sum()),
            "high_error_rows": logged.n_high_error,
        }
        track, rep["gripper"]["clock"] = on_camera_frames(logged, params)
        n = len(track.valid)
        if not track.valid.any():
            dropped.append({"demo_id": did, "reason": "no_valid_tracker_row"})
            continue
        p_tip, q_tip = tip_pose(np.nan_to_num(track.p), track.q, session.T_tool_tip)
        p_tip, q_tip, long_gaps = fill_gaps(
            p_tip, q_tip, track.valid, params.max_gap_frames, params.gap_position
        )
        gaps = _gap_lengths(track.valid)
        rep["gripper"].update(
            {
                "gaps": len(gaps),
                "gap_rows": int(sum(gaps)),
                "longest_gap": int(max(gaps, default=0)),
                "long_gaps": long_gaps,
            }
        )
        if long_gaps:
            flagged.append(
                {
                    "demo_id": did,
                    "reason": "tracker_gap",
                    "detail": f"{len(long_gaps)} gap(s) longer than "
                    f"{params.max_gap_frames} frames, longest "
                    f"{max(g['length'] for g in long_gaps)}",
                }
            )
        mk = by_demo.get(did, markers.iloc[:0])
        rep["unused_individuals"] = sorted(set(mk["individual"].unique()) - set(demo.individuals))
        # camera frames past the tracker's last one have no gripper pose: counted, not used
        camera_frames = int(mk["frame"].max()) + 1 if len(mk) else 0
        rep["gripper"]["camera_frames_beyond"] = max(camera_frames - n, 0)
        rows, missing = [], []
        for inst, otype in demo.individuals.items():
            row, rep["objects"][inst] = scene_row(mk, did, inst, otype, session, n, p_tip, params)
            if row is None:
                missing.append(inst)
            else:
                rows.append(row)
        if missing:
            dropped.append(
                {
                    "demo_id": did,
                    "reason": "no_object_pose",
                    "detail": f"no accepted fit for {missing}",
                }
            )
            flagged[:] = [f for f in flagged if f["demo_id"] != did]
            continue
        scenes.extend(rows)
        steps = np.arange(n)
        trajs.append(
            pd.DataFrame(
                {
                    "demo_id": np.full(n, did, dtype=object),
                    "step": steps,
                    "t": steps / params.rate_hz,
                    "x": p_tip[:, 0],
                    "y": p_tip[:, 1],
                    "z": p_tip[:, 2],
                    "qx": q_tip[:, 0],
                    "qy": q_tip[:, 1],
                    "qz": q_tip[:, 2],
                    "qw": q_tip[:, 3],
                }
            )
        )
        index.append(
            {
                "demo_id": did,
                "task": demo.task,
                "n_steps": n,
                "split": "unassigned",
                "source": session.source,
                "source_demo": did,
                "has_orientation": True,
            }
        )
    grip = [r["gripper"] for r in per_demo.values()]
    rows_total = sum(g["rows"] for g in grip)
    gap_summary = {
        "rows": float(rows_total),
        "rows_filled": float(sum(g.get("gap_rows", 0) for g in grip)),
        "fraction_filled": sum(g.get("gap_rows", 0) for g in grip) / max(rows_total, 1),
        "demos_with_gaps": float(sum(g.get("gaps", 0) > 0 for g in grip)),
        "longest_gap": float(max((g.get("longest_gap", 0) for g in grip), default=0)),
    }
    report = {
        "demos": per_demo,
        "flagged": flagged,
        "dropped": dropped,
        "n_demos": len(session.demos),
        "n_written": len(index),
        "gripper_gaps": gap_summary,
        "params": params.model_dump(),
    }
    return (
        pd.DataFrame(scenes),
        pd.concat(trajs, ignore_index=True) if trajs else pd.DataFrame(),
        pd.DataFrame(index),
        report,
    )


def scene_row(
    markers: pd.DataFrame,
    demo_id: str,
    individual: str,
    object_type: str,
    session: Session,
    n_frames: int,
    tip_world: FloatArray,
    params: FitPosesParams,
) -> tuple[dict[str, Any] | None, dict[str, Any]]:
    """The SceneRow of one object of a demo (None when no frame fits) and its report: its
    template fitted to its markers (a MarkerRow table of the demo) in each of `n_frames` camera
    frames, and the initial pose taken from the frames before the gripper tip (tip_world, (F, 3)
    per camera frame; F = 0: no gripper) comes within reach (`poses.initial_pose`)."""
    cfg = FitConfig(
        params.min_collinearity_ratio,
        params.loo_rms_drop,
        params.loo_min_rms_mm,
        params.max_fit_rms_mm,
    )
    names = list(session.templates[object_type])
    template = np.stack([session.templates[object_type][m] for m in names])
    obs, mask = observed_markers(markers, individual, names, n_frames)
    fits = fit_frames(template, obs, mask, np.arange(n_frames), cfg)
    pose = initial_pose(
        fits, session.T_world_cam, tip_world, params.reach_mm, params.min_frames, params.outlier_mad
    )
    if pose is None:
        return None, {
            "frames_total": n_frames,
            "frames_fitted": 0,
            "rejections": rejection_counts(fits),
        }
    seen = mask[fits.ok].any(axis=0)
    row = {
        "demo_id": demo_id,
        "individual": individual,
        "object_type": object_type,
        **dict(zip("xyz", pose.p.tolist(), strict=True)),
        **dict(zip(("qx", "qy", "qz", "qw"), pose.q.tolist(), strict=True)),
        "has_orientation": True,
        "fit_rms_mm": pose.report["rms_mm_median"],
        "n_markers": int(seen.sum()),
        "n_frames": pose.report["frames_used"],
    }
    return row, pose.report


def _gap_lengths(valid: np.ndarray) -> list[int]:
    edges = np.diff(np.concatenate([[0], (~valid).astype(np.int8), [0]]))
    return (np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)).tolist()
