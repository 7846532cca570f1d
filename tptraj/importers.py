"""Pose-level datasets -> the demo artifacts (scenes, trajectories, index).

Datasets whose object poses are already known skip perception and enter the pipeline here.
Two inputs are supported:

* the documented **pose-level format** (`import_pose_level`): `scenes`, `trajectories` and an
  optional `demos` table, as CSV or Parquet (layout in benchmarks/assembly/README.md);
* the **assembly dataset** (`import_assembly`): the neutral conversion of
  x35yao/TP-Transformer-assembly in `../shared/data/assembly`, with one split manifest and
  seed choosing which demos are used and how they are split.

The first part of this module is pure (DataFrames in, DataFrames + a report out); the readers
that touch files are at the end, in their own section.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from schemas.params.importer import AssemblyImportParams, ImportPosesParams
from tptraj.geometry import quat_continuous
from tptraj.io import read_csv, read_json

QUAT = ["qx", "qy", "qz", "qw"]
XYZ = ["x", "y", "z"]
IDENTITY = (0.0, 0.0, 0.0, 1.0)
# accepted deviation of an input quaternion's norm from 1 before it is renormalised
QUAT_NORM_TOL = 1e-3
SPLITS = ("train", "val", "test", "unassigned")


# a gripper's positions over a whole dataset span hundreds of mm; a dataset in metres, read
# as mm, spans about one
MM_SPAN_AT_LEAST = 10.0


class DatasetFormatError(ValueError):
    """A dataset file breaks its format. The message names file, row, column and expectation."""


def _row(name: str, position: int) -> str:
    """The row of a table's 0-based data position as its file counts it: a CSV's line (the
    header is row 1), a Parquet file's 1-based row."""
    return f"row {position + (2 if name.lower().endswith('.csv') else 1)}"


@dataclass(frozen=True)
class ImportResult:
    """Tables in the SceneRow / TrajectoryRow / IndexRow layouts, and what the import did."""

    scenes: pd.DataFrame
    trajectories: pd.DataFrame
    index: pd.DataFrame
    report: dict[str, Any] = field(default_factory=dict)


# --- shared checks --------------------------------------------------------------------------


def _require_columns(df: pd.DataFrame, required: list[str], name: str) -> None:
    missing = [c for c in required if c not in df.columns]
    if missing:
        raise DatasetFormatError(
            f"{name}: missing column '{missing[0]}' "
            f"(required columns {required}, found {list(df.columns)})"
        )


def _strings(df: pd.DataFrame, column: str, name: str) -> np.ndarray:
    values = df[column].to_numpy(dtype=object)
    bad = np.array([not (isinstance(v, str) and v.strip() != "") for v in values], bool)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise DatasetFormatError(
            f"{name}: {_row(name, row)}, column '{column}': expected a non-empty "
            f"string, got {values[row]!r}"
        )
    return np.asarray([v.strip() for v in values], dtype=object)


def _numbers(df: pd.DataFrame, columns: list[str], name: str) -> np.ndarray:
    """Finite floats (N, len(columns)); a non-numeric, missing or infinite cell is an error."""
    out = np.empty((len(df), len(columns)))
    for j, column in enumerate(columns):
        raw = df[column]
        values = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=np.float64)
        bad = ~np.isfinite(values)
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise DatasetFormatError(
                f"{name}: {_row(name, row)}, column '{column}': expected a finite "
                f"number, got {raw.iloc[row]!r}"
            )
        out[:, j] = values
    return out


def _unit_quaternions(q: np.ndarray, name: str) -> np.ndarray:
    """Renormalise quaternions (N, 4) whose norm is within QUAT_NORM_TOL of 1; refuse others."""
    norm = np.linalg.norm(q, axis=1)
    bad = np.abs(norm - 1.0) > QUAT_NORM_TOL
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise DatasetFormatError(
            f"{name}: {_row(name, row)}, columns {QUAT}: expected a unit quaternion (scalar-last, "
            f"|norm - 1| <= {QUAT_NORM_TOL}), got {q[row].tolist()} with norm {norm[row]:.6f}"
        )
    return q / norm[:, None]


def _orientation(df: pd.DataFrame, declared: bool, name: str, flag: str) -> tuple[np.ndarray, bool]:
    """Quaternions (N, 4) and whether quaternion columns present in the file were ignored."""
    present = [c for c in QUAT if c in df.columns]
    if declared:
        missing = [c for c in QUAT if c not in df.columns]
        if missing:
            raise DatasetFormatError(
                f"{name}: missing column '{missing[0]}' (orientation is declared by params "
                f"import_poses.{flag} = true; set it to false for position-only data)"
            )
        return _unit_quaternions(_numbers(df, QUAT, name), name), False
    return np.tile(np.asarray(IDENTITY), (len(df), 1)), bool(present)


def _continuous_per_demo(demo: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, int]:
    """Sign-continuous quaternions along each demo (rows sorted by demo then step)."""
    out = q.copy()
    flips = 0
    starts = np.flatnonzero(np.r_[True, demo[1:] != demo[:-1]])
    for a, b in zip(starts, np.r_[starts[1:], len(demo)], strict=True):
        fixed = quat_continuous(q[a:b])
        flips += int(np.sum(np.any(fixed != q[a:b], axis=1)))
        out[a:b] = fixed
    return out, flips


def _check_same_objects(scenes: pd.DataFrame, index: pd.DataFrame, name: str) -> None:
    """Every demo of a task must carry the same object instances (models rely on it)."""
    tasks = index.set_index("demo_id")["task"]
    sets: dict[str, tuple[str, ...]] = {
        str(d): tuple(sorted(g)) for d, g in scenes.groupby("demo_id", sort=False)["individual"]
    }
    for task in sorted(index["task"].unique()):
        demos = [d for d in index["demo_id"] if tasks[d] == task]
        first = sets[demos[0]]
        for demo in demos[1:]:
            if sets[demo] != first:
                raise DatasetFormatError(
                    f"{name}: demo {demo!r} (task {task!r}) has objects {list(sets[demo])}, "
                    f"expected the task's objects {list(first)} (as in demo {demos[0]!r})"
                )


def _index_frame(
    demo_ids: list[str],
    tasks: list[str],
    n_steps: list[int],
    splits: list[str],
    source: str,
    has_orientation: bool,
) -> pd.DataFrame:
    return pd.DataFrame(
        {
            "demo_id": pd.Series(demo_ids, dtype=object),
            "task": pd.Series(tasks, dtype=object),
            "n_steps": np.asarray(n_steps, dtype=np.int64),
            "split": pd.Series(splits, dtype=object),
            "source": pd.Series([source] * len(demo_ids), dtype=object),
            "source_demo": pd.Series(demo_ids, dtype=object),
            "has_orientation": np.full(len(demo_ids), has_orientation, dtype=bool),
        }
    )


def scenes_frame(
    demo: np.ndarray,
    individual: np.ndarray,
    object_type: np.ndarray,
    xyz: np.ndarray,
    q: np.ndarray,
    has_orientation: np.ndarray,
) -> pd.DataFrame:
    """A scenes table of given (not fitted) object poses: xyz (n, 3), q (n, 4) scalar-last."""
    n = len(demo)
    df = pd.DataFrame(
        {
            "demo_id": pd.Series(demo, dtype=object),
            "individual": pd.Series(individual, dtype=object),
            "object_type": pd.Series(object_type, dtype=object),
        }
    )
    df[XYZ] = xyz
    df[QUAT] = q
    df["has_orientation"] = has_orientation.astype(bool)
    # pose-level objects are given, not fitted: no markers, no residual
    df["fit_rms_mm"] = np.zeros(n)
    df["n_markers"] = np.zeros(n, dtype=np.int64)
    df["n_frames"] = np.zeros(n, dtype=np.int64)
    return df


# --- the pose-level format ------------------------------------------------------------------


def _pose_level_steps(
    traj: pd.DataFrame, demo: np.ndarray, name: str, rate_hz: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row order (by demo, then `step` or else `t`), steps 0..n-1 and t (s since the demo's
    first row; step / rate_hz without a `t` column)."""
    if "step" in traj.columns:
        step_f = _numbers(traj, ["step"], name)[:, 0]
        if np.any(step_f != np.round(step_f)) or np.any(step_f < 0):
            row = int(np.flatnonzero((step_f != np.round(step_f)) | (step_f < 0))[0])
            raise DatasetFormatError(
                f"{name}: {_row(name, row)}, column 'step': expected an integer "
                f">= 0, got {traj['step'].iloc[row]!r}"
            )
        key = step_f
    elif "t" in traj.columns:
        key = _numbers(traj, ["t"], name)[:, 0]
    else:
        raise DatasetFormatError(
            f"{name}: expected a 'step' or a 't' column, found {list(traj.columns)}"
        )
    order = np.lexsort((key, demo))
    demo_s, key_s = demo[order], key[order]
    same = demo_s[1:] == demo_s[:-1]
    dup = same & (key_s[1:] == key_s[:-1])
    if dup.any():
        row = int(order[np.flatnonzero(dup)[0] + 1])
        col = "step" if "step" in traj.columns else "t"
        raise DatasetFormatError(
            f"{name}: {_row(name, row)}, column '{col}': value "
            f"{traj[col].iloc[row]} repeats within demo {demo[row]!r} "
            "(expected unique values)"
        )
    starts = np.flatnonzero(np.r_[True, ~same])
    run = np.cumsum(np.r_[True, ~same]) - 1
    position = np.arange(len(order)) - starts[run]
    if "step" in traj.columns:
        gap = key_s != position
        if gap.any():
            i = int(np.flatnonzero(gap)[0])
            raise DatasetFormatError(
                f"{name}: {_row(name, int(order[i]))}, column 'step': expected step "
                f"{int(position[i])} "
                f"(steps 0..n-1 without gaps per demo {demo_s[i]!r}), got {int(key_s[i])}"
            )
    if "t" in traj.columns:
        t = _numbers(traj, ["t"], name)[order, 0]
        t = t - t[starts[run]]  # time since the demo's first step
        back = np.flatnonzero((np.diff(t) < 0) & same)
        if back.size:
            raise DatasetFormatError(
                f"{name}: {_row(name, int(order[back[0] + 1]))}, column 't': time "
                f"goes backwards within demo {demo_s[back[0]]!r}"
            )
    else:
        t = position / rate_hz
    return order, position.astype(np.int64), t


def import_pose_level(
    scenes: pd.DataFrame,
    trajectories: pd.DataFrame,
    demos: pd.DataFrame | None,
    params: ImportPosesParams,
    names: dict[str, str] | None = None,
) -> ImportResult:
    """Validate and convert a pose-level dataset.

    scenes: one row per (demo_id, individual): object_type, x, y, z [, qx, qy, qz, qw].
    trajectories: one row per (demo_id, step): step and/or t, x, y, z [, qx, qy, qz, qw].
    demos: optional, one row per demo_id: task [, split]; without it every demo gets
    `params.task`. `names` maps "scenes"/"trajectories"/"demos" to the file names quoted in
    errors. Quaternions are scalar-last; `params.*_orientation` declares whether they exist.
    """
    nm = {"scenes": "scenes", "trajectories": "trajectories", "demos": "demos", **(names or {})}
    scale = 1000.0 if params.length_unit == "m" else 1.0
    report: dict[str, Any] = {
        "format": "pose_level",
        "length_unit": params.length_unit,
        "gripper_orientation": params.gripper_orientation,
        "object_orientation": params.object_orientation,
        "excluded": [],
    }

    _require_columns(scenes, ["demo_id", "individual", "object_type", *XYZ], nm["scenes"])
    s_demo = _strings(scenes, "demo_id", nm["scenes"])
    s_ind = _strings(scenes, "individual", nm["scenes"])
    s_type = _strings(scenes, "object_type", nm["scenes"])
    s_xyz = _numbers(scenes, XYZ, nm["scenes"]) * scale
    s_q, s_ignored = _orientation(
        scenes, params.object_orientation, nm["scenes"], "object_orientation"
    )
    dup = pd.DataFrame({"d": s_demo, "i": s_ind}).duplicated().to_numpy()
    if dup.any():
        row = int(np.flatnonzero(dup)[0])
        raise DatasetFormatError(
            f"{nm['scenes']}: {_row(nm['scenes'], row)}: (demo_id, individual) = "
            f"({s_demo[row]!r}, {s_ind[row]!r}) appears twice"
        )

    _require_columns(trajectories, ["demo_id", *XYZ], nm["trajectories"])
    t_demo = _strings(trajectories, "demo_id", nm["trajectories"])
    order, steps, t = _pose_level_steps(trajectories, t_demo, nm["trajectories"], params.rate_hz)
    t_xyz = _numbers(trajectories, XYZ, nm["trajectories"])[order] * scale
    t_q, t_ignored = _orientation(
        trajectories, params.gripper_orientation, nm["trajectories"], "gripper_orientation"
    )
    span = float(np.ptp(t_xyz, axis=0).max()) if len(t_xyz) else 0.0
    if params.length_unit == "mm" and span < MM_SPAN_AT_LEAST:
        # only then, so a dataset in mm keeps its report's bytes
        report["length_unit_warning"] = (
            f"{nm['trajectories']}: the gripper's positions span {span:.3g} mm over every "
            "demo (a workspace spans hundreds): a dataset in metres? set "
            "import_poses.length_unit: m"
        )
    t_demo = t_demo[order]
    t_q, flips = _continuous_per_demo(t_demo, t_q[order])
    report["quaternion_sign_flips_fixed"] = flips
    report["ignored_quaternion_columns"] = [
        n for n, ign in ((nm["scenes"], s_ignored), (nm["trajectories"], t_ignored)) if ign
    ]

    traj_ids = list(dict.fromkeys(t_demo))
    if demos is not None:
        _require_columns(demos, ["demo_id", "task"], nm["demos"])
        d_id = _strings(demos, "demo_id", nm["demos"])
        d_task = _strings(demos, "task", nm["demos"])
        if "split" in demos.columns:
            d_split = _strings(demos, "split", nm["demos"])
            bad = ~np.isin(d_split, SPLITS)
            if bad.any():
                row = int(np.flatnonzero(bad)[0])
                raise DatasetFormatError(
                    f"{nm['demos']}: {_row(nm['demos'], row)}, column 'split': expected "
                    f"one of {list(SPLITS)}, got {d_split[row]!r}"
                )
        else:
            d_split = np.full(len(demos), "unassigned", dtype=object)
        dup = pd.Series(d_id).duplicated().to_numpy()
        if dup.any():
            row = int(np.flatnonzero(dup)[0])
            raise DatasetFormatError(
                f"{nm['demos']}: {_row(nm['demos'], row)}, column 'demo_id': "
                f"{d_id[row]!r} appears twice"
            )
        listed = list(d_id)
    else:
        if params.task is None:
            raise DatasetFormatError(
                f"no {nm['demos']} file and params 'import_poses.task' is "
                "not set: every demo needs a task"
            )
        listed = traj_ids
        d_task = np.full(len(listed), params.task, dtype=object)
        d_split = np.full(len(listed), "unassigned", dtype=object)

    listed_in = nm["demos"] if demos is not None else nm["trajectories"]
    for table, present in ((nm["trajectories"], set(traj_ids)), (nm["scenes"], set(s_demo))):
        missing = [d for d in listed if d not in present]
        if missing:
            raise DatasetFormatError(f"{listed_in}: demo {missing[0]!r} has no rows in {table}")
    declared = set(listed)
    for table, ids in ((nm["trajectories"], traj_ids), (nm["scenes"], list(dict.fromkeys(s_demo)))):
        extra = [d for d in ids if d not in declared]
        if extra:
            raise DatasetFormatError(
                f"{table}: demo {extra[0]!r} is not listed in {listed_in} "
                "(every demo must be declared; none is dropped silently)"
            )

    traj = pd.DataFrame({"demo_id": pd.Series(t_demo, dtype=object), "step": steps, "t": t})
    traj[XYZ] = t_xyz
    traj[QUAT] = t_q
    rank = {d: i for i, d in enumerate(listed)}
    traj = traj.iloc[np.argsort([rank[d] for d in t_demo], kind="stable")].reset_index(drop=True)
    n_steps = traj.groupby("demo_id", sort=False).size()
    index = _index_frame(
        listed,
        list(d_task),
        [int(n_steps[d]) for d in listed],
        list(d_split),
        params.name,
        params.gripper_orientation,
    )
    s_order = np.lexsort((s_ind, np.asarray([rank[d] for d in s_demo])))
    scenes_out = scenes_frame(
        s_demo[s_order],
        s_ind[s_order],
        s_type[s_order],
        s_xyz[s_order],
        s_q[s_order],
        np.full(len(s_demo), params.object_orientation),
    )
    _check_same_objects(scenes_out, index, nm["scenes"])
    report.update(_summary(index))
    return ImportResult(scenes=scenes_out, trajectories=traj, index=index, report=report)


def _summary(index: pd.DataFrame) -> dict[str, Any]:
    counts = index.groupby(["task", "split"]).size()
    per_task: dict[str, dict[str, int]] = {}
    for key, n in counts.items():
        pair: tuple[Any, Any] = key  # type: ignore[assignment]
        per_task.setdefault(str(pair[0]), {})[str(pair[1])] = int(n)
    return {"n_demos": len(index), "demos_per_task_and_split": per_task}


# --- the assembly dataset -------------------------------------------------------------------


def manifest_roles(splits: dict[str, Any], manifest: str, seed: int) -> dict[str, str]:
    """demo_id ("<task>/<recording_id>") -> "train" | "val" | "test" for one manifest + seed.

    splits: the dataset's splits.json content (files -> manifest -> splits -> task -> seed ->
    train/valid/test lists of recording ids).
    """
    files = splits.get("files", {})
    if manifest not in files:
        raise DatasetFormatError(
            f"splits.json: no manifest {manifest!r} (available: {sorted(files)})"
        )
    entry = files[manifest]
    seeds = [int(s) for s in entry.get("meta", {}).get("seeds", [])]
    if seed not in seeds:
        raise DatasetFormatError(
            f"splits.json: manifest {manifest!r} has no seed {seed} (seeds: {seeds})"
        )
    roles: dict[str, str] = {}
    rename = {"train": "train", "valid": "val", "test": "test"}
    for task, per_seed in entry["splits"].items():
        lists = per_seed[str(seed)]
        for upstream, role in rename.items():
            for recording in lists.get(upstream, []):
                demo = f"{task}/{recording}"
                if demo in roles:
                    raise DatasetFormatError(
                        f"splits.json: {manifest} seed {seed}: {demo!r} is both "
                        f"{roles[demo]!r} and {role!r}"
                    )
                roles[demo] = role
    return roles


def _pad_to(traj: pd.DataFrame, length: int) -> pd.DataFrame:
    """Repeat the last row until the demo has `length` steps (time held at the last stamp)."""
    extra = length - len(traj)
    if extra <= 0:
        return traj
    tail = pd.concat([traj.iloc[[-1]]] * extra, ignore_index=True)
    tail["step"] = np.arange(len(traj), length, dtype=np.int64)
    return pd.concat([traj, tail], ignore_index=True)


def import_assembly(
    demos: pd.DataFrame,
    objects: pd.DataFrame,
    trajectories: pd.DataFrame,
    splits: dict[str, Any],
    params: ImportPosesParams,
) -> ImportResult:
    """The assembly dataset under one manifest and seed.

    demos/objects/trajectories: the dataset's demos, objects and trajectories tables (see its
    README); splits: its splits.json. Demos outside the manifest's train/valid/test lists for
    the seed are excluded and listed in the report with the reason. Scenes are the overhead
    (ZED, `is_initial`) object poses only; objects named in `assembly.drop_objects` are left
    out (reported). Trajectories keep the recorded time since the first row as `t`.
    """
    cfg: AssemblyImportParams = params.assembly
    _require_columns(demos, ["demo_id", "task", "eligible", "upstream_padded_len"], "demos.parquet")
    _require_columns(
        objects, ["demo_id", "individual", "object", "is_initial", *XYZ, *QUAT], "objects.parquet"
    )
    _require_columns(
        trajectories, ["demo_id", "step", "t_seconds", *XYZ, *QUAT], "trajectories.parquet"
    )
    roles = manifest_roles(splits, cfg.manifest, cfg.seed)
    known = set(demos["demo_id"])
    unknown = sorted(set(roles) - known)
    if unknown:
        raise DatasetFormatError(
            f"splits.json: {cfg.manifest} seed {cfg.seed} lists "
            f"{unknown[0]!r}, which demos.parquet does not have"
        )
    excluded: list[dict[str, str]] = []
    kept: list[str] = []
    for rec in demos.itertuples(index=False):
        demo = str(rec.demo_id)
        if not bool(rec.eligible):
            excluded.append(
                {"demo_id": demo, "reason": f"not eligible upstream: {rec.exclusion_reason!s}"}
            )
        elif demo not in roles:
            excluded.append(
                {
                    "demo_id": demo,
                    "reason": f"not in manifest {cfg.manifest} seed {cfg.seed} (train/valid/test)",
                }
            )
        else:
            kept.append(demo)

    drop = set(cfg.drop_objects)
    obj = objects[objects["demo_id"].isin(kept) & objects["is_initial"].astype(bool)]
    obj_key = obj["demo_id"].str.split("/").str[0] + "/" + obj["individual"]
    dropped = obj[obj_key.isin(drop)]
    obj = obj[~obj_key.isin(drop)].reset_index(drop=True)
    dup = obj.duplicated(["demo_id", "individual"]).to_numpy()
    if dup.any():
        row = int(np.flatnonzero(dup)[0])
        raise DatasetFormatError(
            f"objects.parquet: two initial (is_initial) rows for "
            f"{obj['demo_id'].iloc[row]!r} / {obj['individual'].iloc[row]!r}"
        )
    position_only = obj["object"].isin(cfg.position_only_types).to_numpy()
    has_q = np.full(len(obj), params.object_orientation) & ~position_only
    q = np.where(
        has_q[:, None],
        _unit_quaternions(_numbers(obj, QUAT, "objects.parquet"), "objects.parquet"),
        np.asarray(IDENTITY),
    )
    rank = {d: i for i, d in enumerate(kept)}
    ind = obj["individual"].to_numpy(dtype=object)
    order = np.lexsort((ind, np.asarray([rank[d] for d in obj["demo_id"]])))
    scenes = scenes_frame(
        obj["demo_id"].to_numpy(dtype=object)[order],
        ind[order],
        obj["object"].to_numpy(dtype=object)[order],
        _numbers(obj, XYZ, "objects.parquet")[order],
        q[order],
        has_q[order],
    )
    no_scene = [d for d in kept if d not in set(scenes["demo_id"])]
    if no_scene:
        raise DatasetFormatError(
            f"objects.parquet: demo {no_scene[0]!r} has no is_initial object rows"
        )

    traj = trajectories[trajectories["demo_id"].isin(kept)]
    pad_len = demos.set_index("demo_id")["upstream_padded_len"]
    parts, padded = [], []
    groups = dict(tuple(traj.groupby("demo_id", sort=False)))
    for demo in kept:
        g = groups[demo].sort_values("step")
        part = pd.DataFrame(
            {
                "demo_id": pd.Series([demo] * len(g), dtype=object),
                "step": g["step"].to_numpy(dtype=np.int64),
                "t": g["t_seconds"].to_numpy(dtype=np.float64),
            }
        )
        part[XYZ] = _numbers(g, XYZ, "trajectories.parquet")
        part[QUAT] = quat_continuous(
            _unit_quaternions(_numbers(g, QUAT, "trajectories.parquet"), "trajectories.parquet")
        )
        if cfg.pad_to_upstream_length and len(part) < int(pad_len[demo]):
            padded.append({"demo_id": demo, "from": len(part), "to": int(pad_len[demo])})
            part = _pad_to(part, int(pad_len[demo]))
        parts.append(part)
    trajectories_out = pd.concat(parts, ignore_index=True)
    tasks = demos.set_index("demo_id")["task"]
    index = _index_frame(
        kept,
        [str(tasks[d]) for d in kept],
        [len(p) for p in parts],
        [roles[d] for d in kept],
        params.name,
        params.gripper_orientation,
    )
    _check_same_objects(scenes, index, "objects.parquet")
    first = trajectories_out[trajectories_out["step"] == 0][XYZ].to_numpy()
    report: dict[str, Any] = {
        "format": "assembly",
        "manifest": cfg.manifest,
        "seed": cfg.seed,
        "excluded": excluded,
        "n_excluded_by_reason": pd.Series([e["reason"] for e in excluded], dtype=object)
        .value_counts()
        .sort_index()
        .to_dict()
        if excluded
        else {},
        "padded": padded,
        "dropped_objects": [
            {
                "object": k,
                "n_demos": int(n),
                "reason": "declared unreliable (params import_poses.assembly.drop_objects)",
            }
            for k, n in (dropped["demo_id"].str.split("/").str[0] + "/" + dropped["individual"])
            .value_counts()
            .sort_index()
            .items()
        ],
        "position_only_types": list(cfg.position_only_types),
        "object_rows_not_initial_unused": int(
            (objects["demo_id"].isin(kept) & ~objects["is_initial"].astype(bool)).sum()
        ),
        "initial_gripper_position_std_mm": [float(v) for v in first.std(axis=0, ddof=1)]
        if len(first) > 1
        else None,
    }
    report.update(_summary(index))
    return ImportResult(scenes=scenes, trajectories=trajectories_out, index=index, report=report)


# --- readers (the only part of this module that touches files) ------------------------------


def project_root(start: str | Path) -> Path:
    """The project root above `start`: the nearest folder holding pyproject.toml or .git.

    Lets a stage resolve dataset paths the same way whether it runs in the project root or
    in benchmarks/assembly (DVC's wdir there).
    """
    here = Path(start).resolve()
    for folder in (here, *here.parents):
        if (folder / "pyproject.toml").is_file() or (folder / ".git").exists():
            return folder
    raise FileNotFoundError(f"no project root (a folder with pyproject.toml or .git) above {here}")


def resolve_dataset(source: str, start: str | Path = ".") -> Path:
    """`source` relative to the project root (absolute paths stay); a clear error if absent."""
    path = Path(source)
    if not path.is_absolute():
        path = (project_root(start) / path).resolve()
    if not path.is_dir():
        raise FileNotFoundError(
            f"import_poses.source: dataset folder {source!r} not found "
            f"(resolved relative to the project root: {path})"
        )
    return path


def _read_any(folder: Path, stem: str, required: bool) -> tuple[pd.DataFrame | None, str]:
    found = [
        folder / f"{stem}.{ext}"
        for ext in ("parquet", "csv")
        if (folder / f"{stem}.{ext}").is_file()
    ]
    if len(found) > 1:
        raise DatasetFormatError(f"{folder}: both {stem}.parquet and {stem}.csv exist (keep one)")
    if not found:
        if required:
            raise FileNotFoundError(f"{folder}: expected {stem}.csv or {stem}.parquet")
        return None, f"{stem}.csv"
    path = found[0]
    if path.suffix == ".parquet":
        df = pd.read_parquet(path)
    else:
        text = {c: str for c in ("demo_id", "individual", "object_type", "task", "split")}
        df = read_csv(path, dtype=text, keep_default_na=False, na_values=[""])
    for col in df.columns:
        if df[col].dtype != object and pd.api.types.is_string_dtype(df[col].dtype):
            df[col] = df[col].astype(object)
    return df, str(path)


def read_pose_level(folder: str | Path, params: ImportPosesParams) -> ImportResult:
    """Read a pose-level dataset folder (scenes/trajectories[/demos] .csv or .parquet)."""
    d = Path(folder)
    scenes, s_name = _read_any(d, "scenes", required=True)
    traj, t_name = _read_any(d, "trajectories", required=True)
    demos, d_name = _read_any(d, "demos", required=False)
    assert scenes is not None and traj is not None
    result = import_pose_level(
        scenes, traj, demos, params, {"scenes": s_name, "trajectories": t_name, "demos": d_name}
    )
    result.report["files"] = [s_name, t_name] + ([d_name] if demos is not None else [])
    return result


def read_assembly(folder: str | Path, params: ImportPosesParams) -> ImportResult:
    """Read the assembly dataset folder (demos/objects/trajectories parquet + splits.json)."""
    d = Path(folder)
    for name in ("demos.parquet", "objects.parquet", "trajectories.parquet", "splits.json"):
        if not (d / name).is_file():
            raise FileNotFoundError(f"{d}: assembly dataset file {name} not found")
    splits = read_json(d / "splits.json")
    tables = []
    for name in ("demos", "objects", "trajectories"):
        df = pd.read_parquet(d / f"{name}.parquet")
        for col in df.columns:
            if pd.api.types.is_string_dtype(df[col].dtype):
                df[col] = df[col].astype(object)
        tables.append(df)
    result = import_assembly(tables[0], tables[1], tables[2], splits, params)
    result.report["files"] = [
        str(d / n)
        for n in ("demos.parquet", "objects.parquet", "trajectories.parquet", "splits.json")
    ]
    return result


def read_dataset(params: ImportPosesParams, start: str | Path = ".") -> ImportResult:
    """Resolve `params.source` from the project root and read it in `params.format`."""
    folder = resolve_dataset(params.source, start)
    reader = read_assembly if params.format == "assembly" else read_pose_level
    result = reader(folder, params)
    result.report["source"] = str(folder)
    return result
