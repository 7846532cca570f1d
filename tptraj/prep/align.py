"""Temporal alignment of each task's demos onto one reference timeline (thesis §3.3.2).

Per task the reference is the demo of median length (the lower median of (n_steps, demo_id)
when the count is even), chosen among the train split by default (`align.reference_from`) so
validation and test demos do not define the timeline. Every demo of every split is aligned
to it by DTW (`tptraj.prep.dtw`, symmetric P=1, slopes in [½, 2]) on the gripper speed
(central differences), cost |v_ref − v_demo|. By default (`align.speed: per_duration`) the
speed is taken per unit of the demo's own duration, ‖dp/du‖ with u = t / duration: the
thesis' raw ‖dp/dt‖ (`mm_per_s`) shrinks everywhere for a slower demo, and DTW then trades
timing for amplitude. On tptraj.sim's lab the two are within ~5 % of each other (mean warp
error ≈ 1.3 steps vs ≈ 3.3 for a linear time map); on demos that differ mainly by a global
speed factor, per_duration halves the error.

The aligned demo lives on the reference timeline: at reference step i its position is the
mean of the demo samples the path maps to i, its orientation their normalised quaternion
mean (`geometry.quat_mean_grouped`), made sign-continuous along the result. Position-only
demos (`index.has_orientation` false) keep identity quaternions. `t` is the reference's.

A demo whose duration ratio to the reference exceeds 2 has no admissible path: with
`on_ratio: drop` it is dropped and reported; with `on_ratio: resample` it is first linearly
resampled (positions linearly, orientations by slerp) to the reference length.

`method: none` passes demos through unchanged, for data that is already phase-aligned
(e.g. a dataset with equal lengths per task and repeated time stamps, where the speed is
undefined); every demo of a task must then have the reference's length.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pandas as pd

from schemas.params.prep import AlignParams
from tptraj.data import POSE, DemoSet
from tptraj.geometry import FloatArray, quat_continuous, quat_mean_grouped, quat_slerp
from tptraj.prep.dtw import IntArray, admissible, dtw, duration_ratio

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


def gripper_speed(
    positions: FloatArray, t: FloatArray, units: str = "mm_per_s", name: str = "gripper_speed"
) -> FloatArray:
    """Speed (T,) of positions (T, 3) sampled at increasing times t (T,), T ≥ 2.

    units: "mm_per_s" = ‖dp/dt‖; "per_duration" = ‖dp/du‖ with u = (t − t_0) / duration,
    i.e. ‖dp/dt‖ · duration — the same profile for a slower execution of the same motion.
    """
    if len(positions) < 2:
        raise ValueError(f"{name}: need ≥ 2 steps, got {len(positions)}")
    if np.any(np.diff(t) <= 0):
        k = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
        raise ValueError(
            f"{name}: times must increase; step {k} has t = {t[k]!r} after "
            f"{t[k - 1]!r} (speed undefined; use align.method: none for data that "
            "is already phase-aligned)"
        )
    v = np.linalg.norm(np.gradient(positions, t, axis=0), axis=1)
    if units == "per_duration":
        return v * float(t[-1] - t[0])
    if units != "mm_per_s":
        raise ValueError(
            f"gripper_speed: units must be 'mm_per_s' or 'per_duration', got {units!r}"
        )
    return v


def choose_reference(index: pd.DataFrame) -> str:
    """demo_id of the median-length demo of an index table (lower median, ties by demo_id)."""
    if len(index) == 0:
        raise ValueError("choose_reference: no demos to choose from")
    ordered = index.sort_values(["n_steps", "demo_id"], kind="stable")
    return str(ordered["demo_id"].iloc[(len(ordered) - 1) // 2])


def resample(poses: FloatArray, n: int) -> FloatArray:
    """Poses (M, 7) resampled linearly in time to n steps (positions lerp, quaternions slerp)."""
    m = len(poses)
    u = np.linspace(0.0, m - 1.0, n)
    lo = np.minimum(np.floor(u).astype(np.int64), m - 1)
    hi = np.minimum(lo + 1, m - 1)
    frac = u - lo
    out = np.empty((n, 7))
    out[:, :3] = poses[lo, :3] * (1 - frac[:, None]) + poses[hi, :3] * frac[:, None]
    out[:, 3:] = quat_continuous(quat_slerp(poses[lo, 3:], poses[hi, 3:], frac))
    return out


def warp_onto_reference(
    poses: FloatArray, ii: IntArray, jj: IntArray, n_ref: int, has_orientation: bool
) -> FloatArray:
    """Demo poses (M, 7) mapped onto n_ref reference steps along the path (ii, jj) (K,):
    per reference step the mean position and normalised mean quaternion of its samples."""
    counts = np.bincount(ii, minlength=n_ref).astype(np.float64)
    out = np.empty((n_ref, 7))
    for axis in range(3):
        out[:, axis] = np.bincount(ii, weights=poses[jj, axis], minlength=n_ref) / counts
    if has_orientation:
        out[:, 3:] = quat_continuous(quat_mean_grouped(poses[jj, 3:], ii, n_ref))
    else:
        out[:, 3:] = IDENTITY
    return out


def warp_stats(ii: IntArray, jj: IntArray, n: int, m: int) -> dict[str, float]:
    """How far a path departs from the linear time map, in demo steps."""
    j_mean = np.bincount(ii, weights=jj, minlength=n) / np.bincount(ii, minlength=n)
    linear = np.arange(n) * ((m - 1) / (n - 1) if n > 1 else 0.0)
    straight = (np.diff(ii) + np.diff(jj)) == 1
    return {
        "max_dev_steps": float(np.max(np.abs(j_mean - linear))),
        "mean_dev_steps": float(np.mean(np.abs(j_mean - linear))),
        "frac_straight_moves": float(straight.mean()) if len(straight) else 0.0,
    }


def _pass_through(
    rows: pd.DataFrame,
    groups: dict[Any, pd.DataFrame],
    ref_id: str,
    n_ref: int,
    aligned: list[pd.DataFrame],
    per_demo: list[dict[str, Any]],
) -> None:
    """`method: none`: every demo of the task must already have the reference's length."""
    for demo_id, n_steps, split in zip(
        rows["demo_id"], rows["n_steps"], rows["split"], strict=True
    ):
        if int(n_steps) != n_ref:
            raise ValueError(
                f"align (method none): demo {demo_id!r} has {int(n_steps)} steps, "
                f"expected {n_ref} like the task's reference {ref_id!r}; "
                "without DTW every demo of a task must have the same length"
            )
        aligned.append(groups[demo_id].sort_values("step"))
        per_demo.append(
            {
                "demo_id": demo_id,
                "task": str(rows["task"].iloc[0]),
                "split": str(split),
                "n_steps_in": int(n_steps),
                "ratio": 1.0,
                "resampled": False,
                "cost_mean": 0.0,
                "max_dev_steps": 0.0,
                "mean_dev_steps": 0.0,
                "frac_straight_moves": 0.0,
            }
        )


def align_demos(demos: DemoSet, params: AlignParams) -> tuple[DemoSet, dict[str, Any]]:
    """Align every demo of `demos` (world mm, with trajectories) to its task's reference.

    Returns the aligned DemoSet (index.n_steps = the reference length of the task) and the
    report: per task its reference and length, per demo its DTW cost and warp statistics,
    and every dropped demo with its reason.
    """
    if demos.trajectories is None:
        raise ValueError("align_demos: the input DemoSet has no trajectories")
    groups = dict(tuple(demos.trajectories.groupby("demo_id", sort=False)))
    index = demos.index.set_index("demo_id", drop=False)
    tasks: dict[str, Any] = {}
    aligned: list[pd.DataFrame] = []
    dropped: list[dict[str, Any]] = []
    per_demo: list[dict[str, Any]] = []
    for task in demos.tasks:
        rows = demos.index[demos.index["task"] == task]
        pool = rows[rows["split"] == "train"] if params.reference_from == "train" else rows
        if len(pool) == 0:
            pool = rows
        ref_id = choose_reference(pool)
        ref = groups[ref_id].sort_values("step")
        ref_t = ref["t"].to_numpy(np.float64)
        n_ref = len(ref)
        tasks[task] = {"reference": ref_id, "n_steps": n_ref, "n_input": len(rows)}
        if params.method == "none":
            _pass_through(rows, groups, ref_id, n_ref, aligned, per_demo)
            tasks[task].update(n_aligned=len(rows), n_dropped=0)
            continue
        ref_speed = gripper_speed(
            ref[["x", "y", "z"]].to_numpy(np.float64),
            ref_t,
            params.speed,
            f"align: reference {ref_id!r}",
        )
        for demo_id in rows["demo_id"]:
            traj = groups[demo_id].sort_values("step")
            poses = traj[POSE].to_numpy(np.float64)
            t = traj["t"].to_numpy(np.float64)
            m = len(poses)
            ratio = duration_ratio(n_ref, m)
            resampled = False
            if not admissible(n_ref, m):
                if params.on_ratio == "drop":
                    dropped.append(
                        {
                            "demo_id": demo_id,
                            "task": task,
                            "n_steps": m,
                            "reference": ref_id,
                            "reference_n_steps": n_ref,
                            "ratio": ratio,
                            "reason": f"duration ratio {ratio:.3f} to the reference "
                            "> 2: no path with slopes in [½, 2]",
                        }
                    )
                    continue
                poses = resample(poses, n_ref)
                t = ref_t
                resampled = True
            speed = gripper_speed(poses[:, :3], t, params.speed, f"align: demo {demo_id!r}")
            cost, ii, jj = dtw(ref_speed, speed)
            has_q = bool(index.at[demo_id, "has_orientation"])
            out = warp_onto_reference(poses, ii, jj, n_ref, has_q)
            frame = pd.DataFrame(out, columns=POSE)
            frame.insert(0, "t", ref_t)
            frame.insert(0, "step", np.arange(n_ref, dtype=np.int64))
            frame.insert(0, "demo_id", demo_id)
            aligned.append(frame)
            per_demo.append(
                {
                    "demo_id": demo_id,
                    "task": task,
                    "split": str(index.at[demo_id, "split"]),
                    "n_steps_in": m,
                    "ratio": ratio,
                    "resampled": resampled,
                    "cost_mean": cost / (n_ref + len(speed)),
                    **warp_stats(ii, jj, n_ref, len(speed)),
                }
            )
        tasks[task]["n_aligned"] = sum(1 for d in per_demo if d["task"] == task)
        tasks[task]["n_dropped"] = sum(1 for d in dropped if d["task"] == task)
    kept = [d["demo_id"] for d in per_demo]
    out_set = demos.select(kept)
    new_index = out_set.index.copy()
    new_index["n_steps"] = new_index["task"].map({k: v["n_steps"] for k, v in tasks.items()})
    new_index["n_steps"] = new_index["n_steps"].astype(np.int64)
    trajectories = (
        pd.concat(aligned, ignore_index=True) if aligned else demos.trajectories.iloc[:0].copy()
    )
    trajectories = (
        trajectories.set_index("demo_id", drop=False)
        .loc[new_index["demo_id"]]
        .reset_index(drop=True)
    )
    result = replace(out_set, index=new_index, trajectories=trajectories)
    report = {
        "n_input": len(demos),
        "n_aligned": len(kept),
        "n_dropped": len(dropped),
        "method": params.method,
        "on_ratio": params.on_ratio,
        "reference_from": params.reference_from,
        "step_pattern": "Sakoe-Chiba symmetric P=1 (local slopes in [1/2, 2])",
        "cost": f"|v_ref - v_demo| on gripper speed ({params.speed}); cost_mean = cost / (N + M)",
        "tasks": tasks,
        "demos": per_demo,
        "dropped": dropped,
    }
    return result, report
