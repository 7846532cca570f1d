"""Task-parameter frames from scenes, and the shared shell of every frame-based model.

A frame is a rigid transform (R, b) built from a demo's scene:
- object frame `<individual>`: b = the object's initial position, R = R(q) of its initial
  orientation. **Position-only objects** (`scenes.has_orientation` false) have no observable
  orientation, so their frame is translation-only (R = I, world axes): we do not invent a yaw.
  Their heading information enters through paired frames instead.
- paired-object frame `<a>><b>`: origin at object a, x axis horizontally toward object b, z
  axis = the vertical (`tptraj.geometry.paired_frame`); defined for position-only objects too.
- global frame `world`: R = I, b = 0 (breaks invariance to moving the whole scene, by design).

Poses map into a frame as p_l = Rᵀ(p − b), q_l = q_R* ⊗ q and back as p = R p_l + b,
q = q_R ⊗ q_l; both are linear in (p, q) (quaternion left-multiplication is the orthogonal
4×4 map `quat_left_matrix`), so Gaussians over the 7-D pose map exactly:
μ_w = M μ_l + c, Σ_w = M Σ_l Mᵀ with M = blockdiag(R, L(q_R)), c = (b, 0).

Quaternion signs: in each frame the local sequences of all demos are flipped as a whole to
agree with the first demo (never per step), and before fusing frames the per-frame world
means are flipped per step to agree with frame 0; outputs are made sign-continuous.

`FrameGaussianModel` is the shell of TP-GMM, KMP, TP-ProMP and the frame/mean baselines:
subclasses learn, per task and frame, a Gaussian per step in local coordinates (`_fit_local`);
prediction maps those to the test scene's frames and fuses them by a product of Gaussians.
Learned per-step local Gaussians do not depend on the scene, so they are computed at fit time.
"""

from __future__ import annotations

import time
from abc import abstractmethod
from dataclasses import dataclass
from itertools import permutations
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from tptraj import io
from tptraj.data import DemoSet, trajectories_frame
from tptraj.geometry import (
    FloatArray,
    axis_vector,
    matrix_to_quat,
    paired_frame,
    quat_align_sequences,
    quat_conjugate,
    quat_continuous,
    quat_left_matrix,
    quat_multiply,
    quat_normalise,
    quat_to_matrix,
)
from tptraj.models.gaussian import gaussian_product
from tptraj.models.protocol import TrajectoryModel, load_arrays, save_arrays

GLOBAL = "world"
PAIR_SEP = ">"


@dataclass(frozen=True)
class FrameSpec:
    objects: bool = True
    pairs: bool = False
    global_frame: bool = False


def common_individuals(scenes: pd.DataFrame, demo_ids: list[str]) -> list[str]:
    """Individuals present in the scene of every demo in `demo_ids`, sorted."""
    sub = scenes[scenes["demo_id"].isin(demo_ids)]
    per_demo = sub.groupby("demo_id")["individual"].apply(set)
    common = set.intersection(*per_demo.tolist()) if len(per_demo) else set()
    return sorted(common)


def frame_names(scenes: pd.DataFrame, demo_ids: list[str], spec: FrameSpec) -> list[str]:
    """Names of the frames a model uses for these demos (objects common to all of them)."""
    objects = common_individuals(scenes, demo_ids)
    names: list[str] = []
    if spec.objects:
        names += objects
    if spec.pairs:
        names += [f"{a}{PAIR_SEP}{b}" for a, b in permutations(objects, 2)]
    if spec.global_frame:
        names.append(GLOBAL)
    if not names:
        raise ValueError(
            f"frame_names: no frames for demos {demo_ids[:3]}…: objects common to "
            f"all scenes = {objects}, spec = {spec}"
        )
    return names


ObjectPose = tuple[FloatArray, FloatArray, bool]  # position (3,), quaternion (4,), has_orientation


def scene_lookup(scenes: pd.DataFrame) -> dict[tuple[str, str], ObjectPose]:
    """(demo_id, individual) -> the object's initial pose, from a SceneRow table."""
    p = scenes[["x", "y", "z"]].to_numpy(np.float64)
    q = scenes[["qx", "qy", "qz", "qw"]].to_numpy(np.float64)
    keys = zip(scenes["demo_id"].astype(str), scenes["individual"].astype(str), strict=True)
    has = scenes["has_orientation"].to_numpy(bool)
    return {k: (p[i], q[i], bool(has[i])) for i, k in enumerate(keys)}


def lookup_object(
    table: dict[tuple[str, str], ObjectPose], demo: str, individual: str, needed_by: str
) -> ObjectPose:
    if (demo, individual) not in table:
        raise ValueError(
            f"scenes: demo {demo!r} has no object {individual!r}, which {needed_by} needs"
        )
    return table[(demo, individual)]


def frame_transforms(
    scenes: pd.DataFrame, demo_ids: list[str], names: list[str], up_axis: str
) -> tuple[FloatArray, FloatArray]:
    """Rotations R (N, F, 3, 3) and origins b (N, F, 3) of the named frames in each demo's scene."""
    up = axis_vector(up_axis)
    table = scene_lookup(scenes)
    n, n_frames = len(demo_ids), len(names)
    rot = np.broadcast_to(np.eye(3), (n, n_frames, 3, 3)).copy()
    origin = np.zeros((n, n_frames, 3))
    why = f"the model's frames ({names})"
    for i, demo in enumerate(demo_ids):
        for f, name in enumerate(names):
            if name == GLOBAL:
                continue
            if PAIR_SEP in name:
                a, b = name.split(PAIR_SEP)
                pa = lookup_object(table, demo, a, why)[0]
                pb = lookup_object(table, demo, b, why)[0]
                rot[i, f] = paired_frame(pa, pb, up)
                origin[i, f] = pa
                continue
            p, q, has_ori = lookup_object(table, demo, name, why)
            origin[i, f] = p
            if has_ori:
                rot[i, f] = quat_to_matrix(q)
    return rot, origin


def poses_to_local(poses: FloatArray, rot: FloatArray, origin: FloatArray) -> FloatArray:
    """Poses (N, T, 7) in each frame -> (N, F, T, 7), quaternions sign-aligned across demos."""
    p_local = np.einsum("nfji,nftj->nfti", rot, poses[:, None, :, :3] - origin[:, :, None, :])
    q_frame = matrix_to_quat(rot)  # (N, F, 4)
    q_local = quat_multiply(quat_conjugate(q_frame)[:, :, None, :], poses[:, None, :, 3:])
    aligned = np.stack(
        [quat_align_sequences(q_local[:, f], q_local[0, f]) for f in range(rot.shape[1])], axis=1
    )
    return np.concatenate([p_local, aligned], axis=-1)


def pose_maps(rot: FloatArray, origin: FloatArray, dim: int) -> tuple[FloatArray, FloatArray]:
    """Linear maps local -> world: M (N, F, D, D), c (N, F, D), D = 3 (positions) or 7."""
    n, n_frames = rot.shape[:2]
    m = np.zeros((n, n_frames, dim, dim))
    m[..., :3, :3] = rot
    if dim == 7:
        m[..., 3:, 3:] = quat_left_matrix(matrix_to_quat(rot))
    c = np.zeros((n, n_frames, dim))
    c[..., :3] = origin
    return m, c


def fuse_in_world(
    mean_local: FloatArray,
    cov_local: FloatArray,
    rot: FloatArray,
    origin: FloatArray,
    joint: bool = False,
) -> tuple[FloatArray, FloatArray]:
    """Map per-frame local Gaussians (F, T, D), (F, T, D, D) into each demo's world through
    its frames (R (N, F, 3, 3), b (N, F, 3)) and fuse them by a product over frames.

    joint=False (default) drops each frame's position–quaternion cross-covariance before the
    product, i.e. fuses positions and orientations as two products: with it, near-singular
    7-D covariances of disagreeing frames let the fused mean leave the frames' means far
    behind (> 1 m on one synthetic pour scene). Returns mean (N, T, D) and cov (N, T, D, D).
    """
    dim = mean_local.shape[-1]
    if dim == 7 and not joint:
        cov_local = cov_local.copy()
        cov_local[..., :3, 3:] = 0.0
        cov_local[..., 3:, :3] = 0.0
    m, c = pose_maps(rot, origin, dim)
    mean_w = np.einsum("nfde,fte->nftd", m, mean_local) + c[:, :, None, :]  # (N, F, T, D)
    cov_w = np.einsum("nfde,ftea,nfba->nftdb", m, cov_local, m)  # (N, F, T, D, D)
    if dim == 7:
        # the same rotation is ±q; per step, bring every frame's quaternion to frame 0's sign
        dots = np.einsum("nftq,ntq->nft", mean_w[..., 3:], mean_w[:, 0, :, 3:])
        sign = np.where(dots < 0, -1.0, 1.0)
        flip = np.concatenate(
            [np.ones_like(mean_w[..., :3]), np.repeat(sign[..., None], 4, axis=-1)], axis=-1
        )
        mean_w = mean_w * flip
        cov_w = cov_w * flip[..., :, None] * flip[..., None, :]
    mean, cov = gaussian_product(np.moveaxis(mean_w, 1, 0), np.moveaxis(cov_w, 1, 0))
    return mean, cov


def assemble_poses(mean: FloatArray) -> FloatArray:
    """Poses (N, T, 7) from fused means (N, T, 3 or 7): renormalised, sign-continuous
    quaternions; identity where the model has no orientation."""
    n, steps, dim = mean.shape
    poses = np.zeros((n, steps, 7))
    poses[..., :3] = mean[..., :3]
    if dim == 7:
        q = quat_normalise(mean[..., 3:])
        poses[..., 3:] = np.stack([quat_continuous(qi) for qi in q])
    else:
        poses[..., 6] = 1.0
    return poses


def step_time(n_steps: int) -> FloatArray:
    """Normalised time s ∈ [0, 1] of the steps of a task, shape (T,)."""
    return np.linspace(0.0, 1.0, n_steps) if n_steps > 1 else np.zeros(1)


def task_n_steps(demos: DemoSet, task: str) -> int:
    steps = sorted(int(n) for n in demos.index.loc[demos.index["task"] == task, "n_steps"].unique())
    if not steps:
        raise ValueError(f"task {task!r}: no demos (tasks: {sorted(map(str, demos.tasks))})")
    if len(steps) != 1:
        raise ValueError(
            f"task {task!r}: demos have different n_steps {steps}; "
            "expected DTW-aligned demos of one length per task"
        )
    return steps[0]


def rate_hz(demos: DemoSet) -> float:
    """Sampling rate of the demos' trajectories (from t of consecutive steps)."""
    assert demos.trajectories is not None
    tr = demos.trajectories
    first = tr[tr["demo_id"] == tr["demo_id"].iloc[0]].sort_values("step")
    if len(first) < 2:
        raise ValueError("rate_hz: need demos with ≥ 2 steps")
    dt = float(first["t"].iloc[1] - first["t"].iloc[0])
    if dt <= 0:
        raise ValueError(f"trajectories: demo {first['demo_id'].iloc[0]!r} has t not increasing")
    return 1.0 / dt


@dataclass
class TaskState:
    """What a frame-based model learned for one task."""

    frames: list[str]
    has_orientation: bool
    n_steps: int
    rate_hz: float
    mean: FloatArray  # (F, T, D) per-step local means
    cov: FloatArray  # (F, T, D, D) per-step local covariances
    info: dict[str, Any]  # JSON-able extras (selected hyperparameters, fit time)


class FrameGaussianModel(TrajectoryModel):
    """Shell: one TaskState per task; predict = local Gaussians -> world -> product."""

    def frame_spec(self) -> FrameSpec:
        cfg: Any = self.config
        return FrameSpec(
            objects=cfg.object_frames, pairs=cfg.paired_frames, global_frame=cfg.global_frame
        )

    @property
    def up_axis(self) -> str:
        return str(getattr(self.config, "up_axis", "y"))

    @abstractmethod
    def _fit_local(
        self, local: FloatArray, s: FloatArray, rng: np.random.Generator
    ) -> tuple[FloatArray, FloatArray, dict[str, Any]]:
        """local (N, F, T, D) demos in each frame, s (T,) normalised time
        -> per-step mean (F, T, D), cov (F, T, D, D), JSON-able info."""

    def _local_demos(self, demos: DemoSet, frames: list[str], dim: int) -> FloatArray:
        ids = demos.demo_ids
        rot, origin = frame_transforms(demos.scenes, ids, frames, self.up_axis)
        return poses_to_local(demos.trajectory_array(ids), rot, origin)[..., :dim]

    def _fit_task(self, train: DemoSet, val: DemoSet | None, rng: np.random.Generator) -> TaskState:
        has_ori = bool(train.index["has_orientation"].any())
        dim = 7 if has_ori else 3
        frames = frame_names(train.scenes, train.demo_ids, self.frame_spec())
        local = self._local_demos(train, frames, dim)
        n_steps = local.shape[2]
        mean, cov, info = self._fit_local(local, step_time(n_steps), rng)
        return TaskState(frames, has_ori, n_steps, rate_hz(train), mean, cov, info)

    def _fit(self, train: DemoSet, val: DemoSet | None, rng: np.random.Generator) -> None:
        self.tasks_: dict[str, TaskState] = {}
        self.fit_seconds_ = {}
        for task in train.tasks:
            start = time.perf_counter()
            sub = train.task(task)
            task_n_steps(sub, task)
            sub_val = val.task(task) if val is not None and task in val.tasks else None
            self.tasks_[task] = self._fit_task(sub, sub_val, rng)
            self.fit_seconds_[task] = time.perf_counter() - start

    def predict_task(self, state: TaskState, request: DemoSet) -> FloatArray:
        """Poses (N, T, 7) for the demos of one task in `request` (normalised units)."""
        rot, origin = frame_transforms(request.scenes, request.demo_ids, state.frames, self.up_axis)
        joint = bool(getattr(self.config, "joint_orientation", False))
        mean, _ = fuse_in_world(state.mean, state.cov, rot, origin, joint)
        return assemble_poses(mean)

    def _predict(self, request: DemoSet) -> pd.DataFrame:
        return predict_per_task(request, self.tasks_, self.predict_task)

    def _save_state(self, directory: Path) -> None:
        save_task_states(directory, self.tasks_)

    def _load_state(self, directory: Path) -> None:
        self.tasks_ = load_task_states(directory)


def predict_per_task(request: DemoSet, states: dict[str, Any], predict_task: Any) -> pd.DataFrame:
    """Concatenate per-task predictions in the request's demo order (TrajectoryRow table)."""
    parts: dict[str, pd.DataFrame] = {}
    for task in request.tasks:
        if task not in states:
            raise ValueError(
                f"predict: task {task!r} was not in the training set (known: {sorted(states)})"
            )
        sub = request.task(task)
        state = states[task]
        for demo, n in zip(sub.index["demo_id"], sub.index["n_steps"], strict=True):
            if int(n) != state.n_steps:
                raise ValueError(
                    f"predict: demo {demo!r} asks for n_steps = {int(n)}, task "
                    f"{task!r} was fitted with {state.n_steps} (DTW length)"
                )
        poses = predict_task(state, sub)
        df = trajectories_frame(sub.demo_ids, poses, state.rate_hz)
        parts.update({str(d): g for d, g in df.groupby("demo_id", sort=False)})
    return pd.concat([parts[d] for d in request.demo_ids], ignore_index=True)


def save_task_states(directory: Path, states: dict[str, TaskState]) -> None:
    meta: dict[str, Any] = {}
    arrays: dict[str, np.ndarray] = {}
    for i, (task, s) in enumerate(sorted(states.items())):
        meta[task] = {
            "key": i,
            "frames": s.frames,
            "has_orientation": s.has_orientation,
            "n_steps": s.n_steps,
            "rate_hz": s.rate_hz,
            "info": s.info,
        }
        arrays[f"t{i}_mean"] = s.mean
        arrays[f"t{i}_cov"] = s.cov
    io.write_json({"tasks": meta}, directory / "state.json")
    save_arrays(directory / "state.npz", arrays)


def load_task_states(directory: Path) -> dict[str, TaskState]:
    meta = io.read_json(directory / "state.json")["tasks"]
    arrays = load_arrays(directory / "state.npz")
    out = {}
    for task, m in meta.items():
        key = m["key"]
        out[task] = TaskState(
            list(m["frames"]),
            bool(m["has_orientation"]),
            int(m["n_steps"]),
            float(m["rate_hz"]),
            arrays[f"t{key}_mean"],
            arrays[f"t{key}_cov"],
            dict(m["info"]),
        )
    return out
