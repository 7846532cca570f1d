"""The three reference baselines every claim must beat (design.md §6).

- `mean`: per task, the per-step mean of the training demos; it ignores the scene.
- `ridge`: per task and step, a ridge regression of the gripper pose on the objects' initial
  positions (all steps solved at once; intercept unpenalised; λ picked on the validation split
  by position ADE, `default_lambda` without one). With `orientation_features: poses` (the
  default) the quaternion has its own regression, on the objects' positions and sign-fixed
  quaternions, λ picked by the validation NDQ.
- `ridge_select`: `ridge` on the objects a greedy forward selection picks on the validation
  split (with λ): objects that a task does not handle only add noise to a regression fitted on
  a handful of demos. Without a validation split it is `ridge` on every object.
- `frame_mean`: per task, the per-step mean of the training trajectories expressed in one
  frame (object, paired-object or world), mapped back through the test scene's frame; the frame
  is picked on the validation split (on the training split when there is none) — TP-GMM's idea
  with one component and one frame.

Quaternions are averaged/regressed component-wise after per-sequence sign alignment, then
renormalised (the tight clusters of aligned data make that accurate).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from schemas.params.baselines import FrameMeanConfig, MeanConfig, RidgeConfig
from tptraj import io
from tptraj.data import DemoSet
from tptraj.geometry import (
    FloatArray,
    ndq,
    quat_align_sequences,
    quat_normalise,
    quat_positive_w,
)
from tptraj.models.frames import (
    FrameGaussianModel,
    FrameSpec,
    TaskState,
    assemble_poses,
    common_individuals,
    frame_names,
    frame_transforms,
    fuse_in_world,
    lookup_object,
    predict_per_task,
    rate_hz,
    scene_lookup,
    task_n_steps,
)
from tptraj.models.protocol import TrajectoryModel, load_arrays, register, save_arrays


def position_ade(pred: FloatArray, truth: FloatArray) -> float:
    """Mean Euclidean position error of poses (N, T, ≥3), in their units."""
    return float(np.mean(np.linalg.norm(pred[..., :3] - truth[..., :3], axis=-1)))


def _unit_cov(n_frames: int, steps: int, dim: int) -> FloatArray:
    return np.broadcast_to(np.eye(dim), (n_frames, steps, dim, dim)).copy()


@register
class MeanBaseline(FrameGaussianModel):
    name = "mean"
    config_class = MeanConfig

    def frame_spec(self) -> FrameSpec:
        return FrameSpec(objects=False, pairs=False, global_frame=True)

    def _fit_local(
        self, local: FloatArray, s: FloatArray, rng: np.random.Generator
    ) -> tuple[FloatArray, FloatArray, dict[str, Any]]:
        mean = local.mean(axis=0)  # (F=1, T, D)
        return mean, _unit_cov(*mean.shape), {}


@register
class FrameMeanBaseline(FrameGaussianModel):
    name = "frame_mean"
    config_class = FrameMeanConfig

    def _fit_local(
        self, local: FloatArray, s: FloatArray, rng: np.random.Generator
    ) -> tuple[FloatArray, FloatArray, dict[str, Any]]:
        mean = local.mean(axis=0)
        return mean, _unit_cov(*mean.shape), {}

    def _fit_task(self, train: DemoSet, val: DemoSet | None, rng: np.random.Generator) -> TaskState:
        has_ori = bool(train.index["has_orientation"].any())
        dim = 7 if has_ori else 3
        frames = frame_names(train.scenes, train.demo_ids, self.frame_spec())
        local = self._local_demos(train, frames, dim)
        mean, cov, _ = self._fit_local(local, np.zeros(local.shape[2]), rng)
        judge = val if val is not None and len(val) > 0 else train
        truth = judge.trajectory_array()
        rot, origin = frame_transforms(judge.scenes, judge.demo_ids, frames, self.up_axis)
        scores = {}
        for f, name in enumerate(frames):
            pred, _ = fuse_in_world(
                mean[f : f + 1], cov[f : f + 1], rot[:, f : f + 1], origin[:, f : f + 1]
            )
            scores[name] = position_ade(assemble_poses(pred), truth)
        best = min(frames, key=lambda n: scores[n])
        k = frames.index(best)
        info = {
            "frame": best,
            "selected_on": "val" if judge is val else "train",
            "candidate_ade": scores,
        }
        return TaskState(
            [best], has_ori, local.shape[2], rate_hz(train), mean[k : k + 1], cov[k : k + 1], info
        )


@dataclass
class LinearMap:
    """y ≈ (x − x_mean) @ weights + y_mean, fitted with penalty `lam`."""

    lam: float
    x_mean: FloatArray  # (P,)
    y_mean: FloatArray  # (Q,)
    weights: FloatArray  # (P, Q)

    def __call__(self, x: FloatArray) -> FloatArray:
        return (x - self.x_mean) @ self.weights + self.y_mean  # (N, P) -> (N, Q)

    def arrays(self, prefix: str) -> dict[str, FloatArray]:
        """The map's arrays under `prefix` (its λ goes to the JSON meta)."""
        return {
            f"{prefix}x_mean": self.x_mean,
            f"{prefix}y_mean": self.y_mean,
            f"{prefix}weights": self.weights,
        }

    @classmethod
    def from_arrays(cls, lam: float, arrays: dict[str, FloatArray], prefix: str) -> LinearMap:
        return cls(
            lam, arrays[f"{prefix}x_mean"], arrays[f"{prefix}y_mean"], arrays[f"{prefix}weights"]
        )


@dataclass
class RidgeState:
    objects: list[str]
    has_orientation: bool
    n_steps: int
    rate_hz: float
    pose: LinearMap  # object positions (P,) -> the T steps' poses (T·D,), D = 7 or 3
    info: dict[str, Any]
    # the quaternion's own regression on object poses, (T·4,) outputs; None: the pose's above
    orientation: LinearMap | None = None


def object_features(demos: DemoSet, objects: list[str]) -> FloatArray:
    """Flattened initial positions of the named objects, (N, 3·len(objects))."""
    table = scene_lookup(demos.scenes)
    why = f"the ridge baseline's features ({objects})"
    return np.stack(
        [
            np.concatenate([lookup_object(table, d, o, why)[0] for o in objects])
            for d in demos.demo_ids
        ]
    )


def object_pose_features(demos: DemoSet, objects: list[str]) -> FloatArray:
    """Initial positions and quaternions of the named objects, (N, 7·len(objects)); each
    quaternion with qw ≥ 0 (q and −q are one rotation), zeros where its orientation is unknown."""
    table = scene_lookup(demos.scenes)
    why = f"the ridge baseline's orientation features ({objects})"
    rows = []
    for d in demos.demo_ids:
        parts = []
        for o in objects:
            p, q, known = lookup_object(table, d, o, why)
            parts += [p, quat_positive_w(q) if known else np.zeros(4)]
        rows.append(np.concatenate(parts))
    return np.stack(rows)


def val_position_ade(
    train: DemoSet,
    val: DemoSet,
    y: FloatArray,
    step_shape: tuple[int, int],
    lambdas: list[float],
    objects: list[str],
) -> dict[str, float]:
    """Validation position ADE per λ (keyed by repr) of the ridge of the train targets
    y (N, T·D) on `objects`' positions; step_shape is (T, D)."""
    x, xv = object_features(train, objects), object_features(val, objects)
    truth = val.trajectory_array()
    out = {}
    for lam in lambdas:
        pred = LinearMap(lam, *ridge_fit(x, y, lam))(xv).reshape(len(val), *step_shape)
        out[repr(lam)] = position_ade(pred, truth)
    return out


def lowest_score(score: Callable[[list[str]], dict[str, float]], chosen: list[str]) -> float:
    """The best of `score(chosen)`'s values (over λ): what forward selection minimises."""
    return min(score(chosen).values())


def fit_orientation(
    train: tuple[FloatArray, FloatArray],
    val: tuple[FloatArray, FloatArray] | None,
    lambdas: list[float],
    default_lambda: float,
) -> tuple[LinearMap, dict[str, float]]:
    """Per-step ridge of quaternions on features. train and val are (features (N, P),
    quaternions (N, T, 4) sign-aligned per step); λ is the one of `lambdas` with the lowest
    validation NDQ (`default_lambda` without validation). Returns the map and the NDQ per λ."""
    x, q = train
    y = q.reshape(len(q), -1)
    scores: dict[str, float] = {}
    if val is not None:
        xv, qv = val
        for lam in lambdas:
            pred = LinearMap(lam, *ridge_fit(x, y, lam))(xv).reshape(qv.shape)
            scores[repr(lam)] = float(ndq(quat_normalise(pred), qv).mean())
    lam = min(lambdas, key=lambda v: scores[repr(v)]) if scores else default_lambda
    return LinearMap(lam, *ridge_fit(x, y, lam)), scores


def select_forward(
    candidates: list[str], score: Callable[[list[str]], float]
) -> tuple[list[str], list[dict[str, Any]]]:
    """Greedy forward selection: start from no object, add the candidate that lowers
    `score` (of a non-empty subset, in candidate order) most, stop when none lowers it.
    Returns the chosen subset in candidate order and each round's scores."""
    chosen: list[str] = []
    best, rounds = np.inf, []
    while len(chosen) < len(candidates):
        trials = {
            o: score([c for c in candidates if c in chosen or c == o])
            for o in candidates
            if o not in chosen
        }
        pick = min(trials, key=lambda o: trials[o])
        improves = trials[pick] < best
        rounds.append({"scores": trials, "added": pick if improves else None})
        if not improves:
            break
        best, chosen = trials[pick], [*chosen, pick]
    return [c for c in candidates if c in chosen], rounds


def ridge_fit(
    x: FloatArray, y: FloatArray, lam: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Ridge with unpenalised intercept. x (N, P), y (N, Q) -> x_mean, y_mean, W (P, Q)."""
    xm, ym = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - xm, y - ym
    w = np.linalg.solve(xc.T @ xc + lam * np.eye(x.shape[1]), xc.T @ yc)
    return xm, ym, w


@register
class RidgeBaseline(TrajectoryModel):
    name = "ridge"
    config_class = RidgeConfig
    selects_objects = False  # ridge_select: the objects are chosen on the validation split

    def _targets(self, demos: DemoSet, dim: int, reference: FloatArray | None) -> FloatArray:
        poses = demos.trajectory_array()[..., :dim]
        if dim == 7:
            ref = poses[0, :, 3:] if reference is None else reference
            poses[..., 3:] = quat_align_sequences(poses[..., 3:], ref)
        return poses

    def _fit(self, train: DemoSet, val: DemoSet | None, rng: np.random.Generator) -> None:
        cfg = self.config
        assert isinstance(cfg, RidgeConfig)
        self.tasks_: dict[str, RidgeState] = {}
        self.fit_seconds_ = {}
        for task in train.tasks:
            start = time.perf_counter()
            sub = train.task(task)
            steps = task_n_steps(sub, task)
            has_ori = bool(sub.index["has_orientation"].any())
            dim = 7 if has_ori else 3
            objects = common_individuals(sub.scenes, sub.demo_ids)
            poses = self._targets(sub, dim, None)
            y = poses.reshape(len(sub), -1)
            sub_val = val.task(task) if val is not None and task in val.tasks else None
            scores: dict[str, float] = {}
            info: dict[str, Any] = {}
            if sub_val is not None and len(sub_val) > 0:
                val_ade = partial(val_position_ade, sub, sub_val, y, (steps, dim), cfg.lambdas)
                if self.selects_objects:
                    objects, info["selection"] = select_forward(
                        objects, partial(lowest_score, val_ade)
                    )
                scores = val_ade(objects)
                lam_best = min(cfg.lambdas, key=lambda v: scores[repr(v)])
            else:
                lam_best = cfg.default_lambda
            pose = LinearMap(lam_best, *ridge_fit(object_features(sub, objects), y, lam_best))
            orientation = None
            if has_ori and cfg.orientation_features == "poses":
                judge = None
                if sub_val is not None and len(sub_val) > 0:
                    judge = (
                        object_pose_features(sub_val, objects),
                        sub_val.trajectory_array()[..., 3:],
                    )
                orientation, info["val_ndq"] = fit_orientation(
                    (object_pose_features(sub, objects), poses[..., 3:]),
                    judge,
                    cfg.lambdas,
                    cfg.default_lambda,
                )
            self.tasks_[task] = RidgeState(
                objects,
                has_ori,
                steps,
                rate_hz(sub),
                pose,
                {"val_ade": scores, **info},
                orientation,
            )
            self.fit_seconds_[task] = time.perf_counter() - start

    def _predict_task(self, state: RidgeState, request: DemoSet) -> FloatArray:
        x = object_features(request, state.objects)
        dim = 7 if state.has_orientation else 3
        mean = state.pose(x).reshape(len(request), state.n_steps, dim)
        if state.orientation is not None:
            q = state.orientation(object_pose_features(request, state.objects))
            mean[..., 3:] = q.reshape(len(request), state.n_steps, 4)
        return assemble_poses(mean)

    def _predict(self, request: DemoSet) -> pd.DataFrame:
        return predict_per_task(request, self.tasks_, self._predict_task)

    def _save_state(self, directory: Path) -> None:
        meta, arrays = {}, {}
        for i, (task, s) in enumerate(sorted(self.tasks_.items())):
            meta[task] = {
                "key": i,
                "objects": s.objects,
                "has_orientation": s.has_orientation,
                "n_steps": s.n_steps,
                "rate_hz": s.rate_hz,
                "lam": s.pose.lam,
                "orientation_lam": None if s.orientation is None else s.orientation.lam,
                "info": s.info,
            }
            arrays.update(s.pose.arrays(f"t{i}_"))
            if s.orientation is not None:
                arrays.update(s.orientation.arrays(f"t{i}_q_"))
        io.write_json({"tasks": meta}, directory / "state.json")
        save_arrays(directory / "state.npz", arrays)

    def _load_state(self, directory: Path) -> None:
        meta = io.read_json(directory / "state.json")["tasks"]
        arrays = load_arrays(directory / "state.npz")
        self.tasks_ = {}
        for task, m in meta.items():
            k = m["key"]
            orientation = None
            if m.get("orientation_lam") is not None:
                orientation = LinearMap.from_arrays(float(m["orientation_lam"]), arrays, f"t{k}_q_")
            self.tasks_[task] = RidgeState(
                list(m["objects"]),
                bool(m["has_orientation"]),
                int(m["n_steps"]),
                float(m["rate_hz"]),
                LinearMap.from_arrays(float(m["lam"]), arrays, f"t{k}_"),
                dict(m["info"]),
                orientation,
            )


@register
class RidgeSelectBaseline(RidgeBaseline):
    name = "ridge_select"
    selects_objects = True
