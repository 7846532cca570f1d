"""Rotation augmentation (thesis §3.3.3).

For each training demo, `copies` new demos: draw a step p uniformly from the demo's steps
and an angle θ uniformly from [angle_min_deg, angle_max_deg) (default the full circle),
then rotate the whole scene — every gripper position and orientation, every object position
and orientation — by θ about the vertical axis (`scene.up_axis`, signed) through the
gripper's position at step p:  x' = R (x − p) + p,  q' = q_R ⊗ q.  Orientations that are not
known (`has_orientation` false, identity quaternions) stay identity. With `pivot: start`, p
is always step 0, so every copy starts where its demo started (a fixed home position).
With `gripper_orientation: keep`, the gripper's quaternions are copied unrotated (its
positions and the objects still turn). With `start_blend` f > 0, the gripper's angle at step t
is θ·w(t), θ taken the short way round (in [−180°, 180°]: a copy drawn at 350° ramps in by
−10°, which ends at the same pose), w rising as half a cosine from 0 at step 0 to 1 at step
f·(T − 1) and 1 after it (same pivot): every copy starts at its demo's recorded start pose,
as a demonstrator who always leaves from one home pose would, and reaches the turned objects;
the objects turn by the full θ.

Augmentation runs on the normalised data. Normalisation is isotropic (one scale for x, y,
z), so it maps world space to normalised space by a similarity: a rotation about the
vertical line through p in normalised space is the same rotation about the vertical line
through the corresponding world point, a rigid motion of the real scene.

Output: only the train split — the originals, then their copies. A copy is named
`<demo_id>~aug<k>` with `index.source = "augment"` and `index.source_demo` = the original.
`method: none` passes the train split through unchanged. Draws come from one seeded
generator, per demo in index order, (p, θ) per copy.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd

from schemas.params.prep import AugmentParams
from tptraj.data import DemoSet
from tptraj.geometry import (
    FloatArray,
    axis_vector,
    quat_about_axis,
    quat_multiply,
    quat_rotate,
    wrap_angle,
)

QUAT = ["qx", "qy", "qz", "qw"]
POSITION = ["x", "y", "z"]


def rotate_about(
    points: FloatArray, quats: FloatArray | None, pivot: FloatArray, q_rot: FloatArray
) -> tuple[FloatArray, FloatArray | None]:
    """Rotate points (..., 3) and orientations (..., 4) by q_rot (..., 4) about `pivot`
    (..., 3), all broadcasting."""
    moved = quat_rotate(q_rot, points - pivot) + pivot
    return moved, None if quats is None else quat_multiply(q_rot, quats)


def _copies(
    df: pd.DataFrame, ids: list[str], known: np.ndarray, pivots: FloatArray, q_rot: FloatArray
) -> pd.DataFrame:
    """len(ids) rotated copies of a table `df` (R rows): pivots (C, 3), q_rot (C, 1, 4) one
    turn per copy or (C, R, 4) one per row; rows whose orientation is known (R,) get rotated
    quaternions, the others keep theirs."""
    c = len(ids)
    pos, q = rotate_about(
        df[POSITION].to_numpy(np.float64)[None],
        df[QUAT].to_numpy(np.float64)[None],
        pivots[:, None],
        q_rot,
    )
    assert q is not None
    q = np.where(known[None, :, None], q, df[QUAT].to_numpy(np.float64)[None])
    out = pd.concat([df] * c, ignore_index=True)
    out[POSITION] = pos.reshape(-1, 3)
    out[QUAT] = q.reshape(-1, 4)
    out["demo_id"] = np.repeat(np.asarray(ids, dtype=object), len(df))
    return out


def start_ramp(steps: FloatArray, fraction: float) -> FloatArray:
    """The gripper's share of a copy's turn at each step (T,), steps (T,) from 0: half a cosine
    from 0 at step 0 to 1 at `fraction` of the last step, 1 after it."""
    end = max(fraction * float(steps.max()), 1.0)  # at least one step: step 0 stays put
    return 0.5 - 0.5 * np.cos(np.pi * np.clip(steps / end, 0.0, 1.0))


def augment_demos(
    demos: DemoSet, params: AugmentParams, up_axis: str, rng: np.random.Generator
) -> DemoSet:
    """The train split of `demos` plus `params.copies` rotated copies per train demo."""
    train = demos.split("train")
    if params.method == "none" or params.copies == 0:
        return train
    if train.trajectories is None:
        raise ValueError("augment_demos: the input DemoSet has no trajectories")
    up = axis_vector(up_axis)
    lo, hi = np.deg2rad(params.angle_min_deg), np.deg2rad(params.angle_max_deg)
    trajs = {str(k): v for k, v in train.trajectories.groupby("demo_id", sort=False)}
    scenes = {str(k): v for k, v in train.scenes.groupby("demo_id", sort=False)}
    width = len(str(params.copies - 1))
    index_rows, scene_parts, traj_parts = [train.index], [train.scenes], [train.trajectories]
    for row in train.index.to_dict("records"):
        demo_id = str(row["demo_id"])
        traj = trajs[demo_id].sort_values("step")
        scene = scenes[demo_id]
        draws = [
            (int(rng.integers(0, len(traj))), float(rng.uniform(lo, hi)))
            for _ in range(params.copies)
        ]
        if params.pivot == "start":  # same draws (so the angles match), pivot at step 0
            draws = [(0, angle) for _, angle in draws]
        steps = np.array([d[0] for d in draws])
        angles = np.array([d[1] for d in draws])  # (C,)
        q_rot = quat_about_axis(up, angles)  # (C, 4)
        pivots = traj[POSITION].to_numpy(np.float64)[steps]  # (C, 3)
        ids = [f"{demo_id}~aug{k:0{width}d}" for k in range(params.copies)]
        turn_gripper = bool(row["has_orientation"]) and params.gripper_orientation == "rotate"
        q_gripper = q_rot[:, None]  # (C, 1, 4)
        if params.start_blend > 0:
            ramp = start_ramp(traj["step"].to_numpy(np.float64), params.start_blend)  # (T,)
            # the gripper turns the short way round: 350° ramps in as −10°, not as a spin
            short = wrap_angle(angles)  # (C,)
            q_gripper = quat_about_axis(up, short[:, None] * ramp[None, :])  # (C, T, 4)
        traj_parts.append(_copies(traj, ids, np.full(len(traj), turn_gripper), pivots, q_gripper))
        scene_parts.append(
            _copies(scene, ids, scene["has_orientation"].to_numpy(bool), pivots, q_rot[:, None])
        )
        copy_index = pd.DataFrame([row] * params.copies)
        copy_index["demo_id"] = ids
        copy_index["source"] = "augment"
        copy_index["source_demo"] = demo_id
        index_rows.append(copy_index)
    index = pd.concat(index_rows, ignore_index=True)
    index["n_steps"] = index["n_steps"].astype(np.int64)
    return replace(
        train,
        index=index,
        scenes=pd.concat(scene_parts, ignore_index=True),
        trajectories=pd.concat(traj_parts, ignore_index=True),
    )
