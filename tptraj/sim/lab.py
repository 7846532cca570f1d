"""The synthetic lab: random scenes, human-like demonstrations, their recordings in the real
file formats and the ground truth.

`simulate_lab(params, rng, up_axis)` is pure (arrays and DataFrames in memory);
`write_lab(lab, raw_dir, truth_dir)` writes the raw recordings (docs/architecture.md §3) and
the truth tables (§4).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from schemas.contract import ArtifactRow
from schemas.demos import TrajectoryRow
from schemas.params.simulate import SimulateParams
from schemas.truth import TruthDemoRow, TruthMarkerRow, TruthObjectRow, TruthWarpRow
from tptraj.geometry import (
    FloatArray,
    apply_transform,
    invert_transform,
    matrix_to_pose,
    matrix_to_quat,
    pose_to_matrix,
    quat_conjugate,
    quat_continuous,
    quat_multiply,
    quat_rotate,
)
from tptraj.io import write_table
from tptraj.sim import writers
from tptraj.sim.camera import CODE, STATES, StereoRig, detect, make_rig, markov_runs, project
from tptraj.sim.motion import (
    Motion,
    add_tremor,
    segment_durations,
    speed_factors,
    via_point_motion,
)
from tptraj.sim.scene import table_to_world, templates, yaw_quat
from tptraj.sim.tasks import PLANNERS, PUCK_CONTACT_MM, STICK_MM, TaskPlan, start_pose
from tptraj.sim.tracker import NdiRecording, record_tool, tool_to_tip

TRUTH_FILES: dict[str, type[ArtifactRow]] = {
    "demos": TruthDemoRow,
    "objects": TruthObjectRow,
    "markers": TruthMarkerRow,
    "trajectories": TrajectoryRow,
    "warp": TruthWarpRow,
}


@dataclass
class SimDemo:
    demo_id: str
    task: str
    individuals: dict[str, str]  # instance -> object type (DLC individuals)
    columns: list[tuple[str, str]]  # (individual, bodypart) of each tracked point
    left: FloatArray  # (T, M, 3) DLC x, y, likelihood; NaN = empty cell
    right: FloatArray
    ndi: NdiRecording


@dataclass
class SimLab:
    session: dict[str, dict[str, Any]]  # file name in <raw>/session -> JSON object
    demos: list[SimDemo]
    truth: dict[str, pd.DataFrame] = field(default_factory=dict)


@dataclass
class _Demo:
    """One demo during generation (table frame)."""

    demo_id: str
    task: str
    plan: TaskPlan
    motion: Motion
    fault_kind: str = "none"
    fault_offset: float = 0.0
    glitch: tuple[int, int, FloatArray] | None = None


def _faults(n: int, params: SimulateParams, rng: np.random.Generator) -> list[str]:
    """Fault kind per demo of one task: round(fraction·n) faulty ones (at least one when the
    fraction is positive and n ≥ 2), kinds alternating from a random first kind."""
    if params.fault_fraction <= 0 or n < 2:
        return ["none"] * n
    n_faulty = min(n - 1, max(1, round(params.fault_fraction * n)))
    chosen = rng.choice(n, n_faulty, replace=False)
    first = int(rng.integers(len(params.fault_kinds)))
    kinds = ["none"] * n
    for j, i in enumerate(sorted(chosen.tolist())):
        kinds[i] = params.fault_kinds[(first + j) % len(params.fault_kinds)]
    return kinds


def _random_direction(rng: np.random.Generator, vertical: float) -> FloatArray:
    """A unit vector (3,) in the table frame, mostly horizontal (|z| ≤ vertical)."""
    phi = rng.uniform(-np.pi, np.pi)
    z = rng.uniform(-vertical, vertical)
    h = np.sqrt(1.0 - z * z)
    return np.array([h * np.cos(phi), h * np.sin(phi), z])


def _plan_task(
    task: str, params: SimulateParams, rngs: list[np.random.Generator], rng: np.random.Generator
) -> list[_Demo]:
    n = len(rngs)
    speeds = speed_factors(n, params.duration_ratio, rng)
    kinds = _faults(n, params, rng)
    sigma_start = params.start_jitter_mm / np.sqrt(3.0)
    demos = []
    for i, drng in enumerate(rngs):
        offset = np.zeros(3)
        off_mm = 0.0
        if kinds[i] == "wrong_start":
            off_mm = float(
                drng.uniform(params.fault_offset_sigmas, params.fault_offset_sigmas + 4)
                * sigma_start
            )
            offset = off_mm * _random_direction(drng, 0.0)
        start = start_pose(drng, params.start_jitter_mm, offset)
        plan = PLANNERS[task](drng, start)
        canonical = plan.canonical * params.duration_scale
        durations = segment_durations(canonical, drng, float(speeds[i]), params.segment_jitter)
        motion = via_point_motion(plan.via_pos, plan.via_quat, durations, canonical, params.fps)
        motion = add_tremor(motion, drng, params.tremor_mm, params.tremor_deg)
        demos.append(_Demo(f"{task}_{i:03d}", task, plan, motion, kinds[i], off_mm))
    clean = [d for d in demos if d.fault_kind == "none"]
    spread = {
        "start": float(np.max(np.std([d.motion.pos[0] for d in clean], axis=0))),
        "end": float(np.max(np.std([d.motion.pos[-1] for d in clean], axis=0))),
    }
    # a glitch corrupts the start or the end region at random, but neither region gets more
    # than about half of the task's faults: piled-up faulty points inflate each other's σ
    # and mask one another in a small task (two faults in ten demos go one per region)
    n_faulty = sum(d.fault_kind != "none" for d in demos)
    cap = -(-n_faulty // 2) + (1 if n_faulty >= 4 else 0)
    n_region = {"start": sum(d.fault_kind == "wrong_start" for d in demos), "end": 0}
    for d, drng in zip(demos, rngs, strict=True):
        if d.fault_kind != "glitch":
            continue
        region = "start" if drng.uniform() < 0.5 else "end"
        if n_region[region] >= cap:
            region = "end" if region == "start" else "start"
        n_region[region] += 1
        d.fault_offset = float(
            drng.uniform(params.fault_offset_sigmas, params.fault_offset_sigmas + 4)
            * spread[region]
        )
        vec = d.fault_offset * _random_direction(drng, 0.5)
        k = int(drng.integers(4, 11))
        n_frames = len(d.motion.pos)
        first, last = (0, k - 1) if region == "start" else (n_frames - k, n_frames - 1)
        d.glitch = (first, last, vec)
    return demos


def _object_poses(plan: TaskPlan, motion: Motion) -> dict[str, tuple[FloatArray, FloatArray, int]]:
    """Per object: positions (T, 3), quaternions (T, 4) in the table frame and the first frame
    it moves (T when it never moves)."""
    n = len(motion.pos)
    tip = pose_to_matrix(motion.pos, motion.quat)
    out = {}
    for obj in plan.objects:
        pos = np.repeat(obj.pos[None], n, axis=0)
        quat = np.repeat(yaw_quat(obj.yaw)[None], n, axis=0)
        first_move = n
        for att in (a for a in plan.attachments if a.individual == obj.individual):
            g, r = int(motion.via_frames[att.grasp_via]), int(motion.via_frames[att.release_via])
            held = tip[g:r] @ invert_transform(tip[g]) @ pose_to_matrix(obj.pos, yaw_quat(obj.yaw))
            p, q = matrix_to_pose(held)
            # frame g is the rest pose itself (the product above only rounds it)
            p[0], q[0] = obj.pos, yaw_quat(obj.yaw)
            pos[g:r], quat[g:r] = p, q
            pos[r:], quat[r:] = p[-1], q[-1]
            if att.drop_z is not None:
                pos[r:, 2] = att.drop_z
            else:
                # released on the table: it settles upright at its rest height
                heading = quat_rotate(q[-1], np.array([1.0, 0.0, 0.0]))
                pos[r:, 2] = obj.pos[2]
                quat[r:] = yaw_quat(float(np.arctan2(heading[1], heading[0])))
            first_move = min(first_move, g + 1)
        for push in (p for p in plan.pushes if p.individual == obj.individual):
            blade = motion.pos + quat_rotate(motion.quat, np.array([0.0, 0.0, STICK_MM]))
            ahead = (blade - obj.pos) @ push.direction + PUCK_CONTACT_MM
            ahead = np.where(motion.segment >= push.segment, np.maximum(ahead, 0.0), 0.0)
            ahead = np.maximum.accumulate(np.where(motion.segment > push.segment, 0.0, ahead))
            pos = pos + ahead[:, None] * push.direction
            moving = np.flatnonzero(ahead > 0)
            if len(moving):
                first_move = min(first_move, int(moving[0]))
        out[obj.individual] = (pos, quat_continuous(quat), first_move)
    return out


def _neighbours(points: FloatArray) -> np.ndarray:
    d = np.linalg.norm(points[:, None] - points[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    return np.argmin(d, axis=1)


def simulate_lab(params: SimulateParams, rng: np.random.Generator, up_axis: str = "y") -> SimLab:
    """Generate the whole lab from one random generator (seeded from `params.seed` by the
    caller): per task `demos_per_task` demos, their recordings and ground truth."""
    tpl = templates()
    R_wt, centre = table_to_world(up_axis)
    q_wt = matrix_to_quat(R_wt)
    T_wt = np.eye(4)
    T_wt[:3, :3], T_wt[:3, 3] = R_wt, centre
    rig = make_rig(params.camera, R_wt, centre, rng)
    T_cam_world = invert_transform(rig.T_world_cam)
    T_tool_tip = tool_to_tip()
    session = {
        "calibration.json": writers.calibration_json(
            rig, rms_px=round(float(rng.uniform(0.2, 0.4)), 3)
        ),
        "camera_to_world.json": writers.camera_to_world_json(rig),
        # object frames are world-aligned at yaw 0, so the templates are given in world axes
        "templates.json": writers.templates_json(tpl, R_wt),
        "gripper_tool.json": writers.gripper_tool_json(T_tool_tip),
    }
    task_rngs = rng.spawn(len(params.tasks))
    tables: dict[str, list[dict[str, Any]]] = {name: [] for name in TRUTH_FILES}
    demos: list[SimDemo] = []
    for ti, task in enumerate(params.tasks):
        trng = task_rngs[ti]
        drngs = trng.spawn(params.demos_per_task)
        for gi, d in enumerate(_plan_task(task, params, drngs, trng)):
            demo_rng = drngs[gi].spawn(1)[0]
            t0 = params.session_start_unix + 90.0 * (ti * params.demos_per_task + gi)
            demos.append(
                _render(d, tpl, rig, R_wt, q_wt, T_wt, T_cam_world, params, demo_rng, t0, tables)
            )
    truth = {
        name: pd.DataFrame({k: np.concatenate([c[k] for c in cols]) for k in cols[0]})
        for name, cols in tables.items()
    }
    return SimLab(session, demos, truth)


def _render(
    d: _Demo,
    tpl: dict[str, Any],
    rig: StereoRig,
    R_wt: FloatArray,
    q_wt: FloatArray,
    T_wt: FloatArray,
    T_cam_world: FloatArray,
    params: SimulateParams,
    rng: np.random.Generator,
    t0: float,
    tables: dict[str, list[dict[str, Any]]],
) -> SimDemo:
    motion = d.motion
    n = len(motion.pos)
    poses = _object_poses(d.plan, motion)
    individuals = {obj.individual: obj.object_type for obj in d.plan.objects}
    columns: list[tuple[str, str]] = []
    world_pts: list[FloatArray] = []
    table_pts: list[FloatArray] = []
    neighbour: list[np.ndarray] = []
    for obj in d.plan.objects:
        t = tpl[obj.object_type]
        pos, quat, _ = poses[obj.individual]
        pts_t = pos[:, None] + quat_rotate(quat[:, None], t.points[None])  # (T, M_o, 3)
        neighbour.append(_neighbours(t.points) + len(columns))
        columns += [(obj.individual, name) for name in t.names]
        table_pts.append(pts_t)
        world_pts.append(apply_transform(T_wt, pts_t))
    pts_table = np.concatenate(table_pts, axis=1)
    pts_world = np.concatenate(world_pts, axis=1)  # (T, M, 3)
    m = pts_world.shape[1]
    pts_cam = apply_transform(T_cam_world, pts_world)
    uv_l, uv_r = project(rig, pts_cam.reshape(-1, 3))
    uv_l, uv_r = uv_l.reshape(n, m, 2), uv_r.reshape(n, m, 2)

    # the hand (and the stick's blade) hides markers below it from the overhead cameras
    occluders = [motion.pos]
    if d.plan.pushes:
        occluders.append(motion.pos + quat_rotate(motion.quat, np.array([0.0, 0.0, STICK_MM])))
    near = np.zeros((n, m), dtype=bool)
    for occ in occluders:
        horiz = np.linalg.norm(pts_table[..., :2] - occ[:, None, :2], axis=-1)
        near |= (horiz < params.dlc.near_gripper_mm) & (occ[:, None, 2] > pts_table[..., 2] - 20)
    dlc = params.dlc
    enter = np.where(near, dlc.occlusion_enter_near, dlc.occlusion_enter)
    shared = markov_runs(enter, dlc.occlusion_mean_run, rng)
    nb = np.concatenate(neighbour)
    sides = []
    for width_uv in (uv_l, uv_r):
        own = markov_runs(np.full((n, m), 0.3 * dlc.occlusion_enter), dlc.occlusion_mean_run, rng)
        sides.append(detect(width_uv, shared | own, nb, rig.width, rig.height, dlc, rng))
    (left, state_l), (right, state_r) = sides

    tip_w = apply_transform(T_wt, motion.pos)
    tip_q = quat_continuous(quat_multiply(q_wt, motion.quat))
    glitch = None
    if d.glitch is not None:
        first, last, vec = d.glitch
        glitch = (first, last, R_wt @ vec)
    ndi = record_tool(
        tip_w, tip_q, params.ndi, params.fps, t0 + float(rng.uniform(0, 20)), rng, glitch
    )

    ids = np.full(n, d.demo_id, dtype=object)
    frames = np.arange(n)
    tables["trajectories"].append(
        {
            "demo_id": ids,
            "step": frames,
            "t": frames / params.fps,
            "x": tip_w[:, 0],
            "y": tip_w[:, 1],
            "z": tip_w[:, 2],
            "qx": tip_q[:, 0],
            "qy": tip_q[:, 1],
            "qz": tip_q[:, 2],
            "qw": tip_q[:, 3],
        }
    )
    tables["warp"].append(
        {
            "demo_id": ids,
            "frame": frames,
            "phase": motion.phase,
            "segment": motion.segment.astype(np.int64),
        }
    )
    glitch_first, glitch_last = (d.glitch[0], d.glitch[1]) if d.glitch else (-1, -1)
    tables["demos"].append(
        {
            "demo_id": [d.demo_id],
            "task": [d.task],
            "n_frames": [n],
            "duration_s": [(n - 1) / params.fps],
            "mode": [d.plan.mode],
            "faulty": [d.fault_kind != "none"],
            "fault_kind": [d.fault_kind],
            "glitch_first": [glitch_first],
            "glitch_last": [glitch_last],
            "fault_offset_mm": [d.fault_offset],
        }
    )
    obj_rows: dict[str, list[Any]] = {k: [] for k in TruthObjectRow.model_fields}
    for obj in d.plan.objects:
        p0 = apply_transform(T_wt, obj.pos)
        # a rotation about the world up axis: the table-frame yaw conjugated into the world
        q0 = quat_multiply(quat_multiply(q_wt, yaw_quat(obj.yaw)), quat_conjugate(q_wt))
        values = [d.demo_id, obj.individual, obj.object_type, *p0, *q0, poses[obj.individual][2]]
        for key, value in zip(TruthObjectRow.model_fields, values, strict=True):
            obj_rows[key].append(value)
    tables["objects"].append(
        {
            k: np.asarray(
                v, dtype=object if k in ("demo_id", "individual", "object_type") else None
            )
            for k, v in obj_rows.items()
        }
    )
    names = np.array(STATES, dtype=object)
    tables["markers"].append(
        {
            "demo_id": np.full(n * m, d.demo_id, dtype=object),
            "frame": np.repeat(frames, m),
            "individual": np.tile(np.array([c[0] for c in columns], dtype=object), n),
            "bodypart": np.tile(np.array([c[1] for c in columns], dtype=object), n),
            "x": pts_cam[..., 0].ravel(),
            "y": pts_cam[..., 1].ravel(),
            "z": pts_cam[..., 2].ravel(),
            "xw": pts_world[..., 0].ravel(),
            "yw": pts_world[..., 1].ravel(),
            "zw": pts_world[..., 2].ravel(),
            "state_left": names[state_l.ravel()],
            "state_right": names[state_r.ravel()],
        }
    )
    return SimDemo(d.demo_id, d.task, individuals, columns, left, right, ndi)


def write_lab(lab: SimLab, raw_dir: Path, truth_dir: Path) -> dict[str, int]:
    """Write the raw recordings and the truth tables, each directory replaced as a whole
    (built beside the target, then renamed) so no stale demo folder survives a rerun.
    Returns the total bytes written per directory."""
    sizes = {}
    for target, fill in (
        (Path(raw_dir), lambda p: _write_raw(lab, p)),
        (Path(truth_dir), lambda p: _write_truth(lab, p)),
    ):
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
        tmp.chmod(0o755)  # mkdtemp's 0700 would survive the rename
        try:
            fill(tmp)
            if target.exists():
                shutil.rmtree(target)
            os.replace(tmp, target)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp)
        sizes[str(target)] = sum(f.stat().st_size for f in target.rglob("*") if f.is_file())
    return sizes


def _write_raw(lab: SimLab, raw: Path) -> None:
    writers.write_session_json(raw / "session", lab.session)
    writers.write_text(
        raw / "demos.csv",
        writers.demos_csv([(d.demo_id, d.task, d.individuals, "") for d in lab.demos]),
    )
    for d in lab.demos:
        writers.write_text(raw / d.demo_id / "left.csv", writers.dlc_csv(d.columns, d.left))
        writers.write_text(raw / d.demo_id / "right.csv", writers.dlc_csv(d.columns, d.right))
        writers.write_text(raw / d.demo_id / "gripper.csv", writers.ndi_track_csv(d.ndi))


def _write_truth(lab: SimLab, truth: Path) -> None:
    for name, model in TRUTH_FILES.items():
        write_table(lab.truth[name], model, truth / f"{name}.parquet", artifact=f"truth/{name}")


__all__ = ["CODE", "SimDemo", "SimLab", "simulate_lab", "write_lab"]
