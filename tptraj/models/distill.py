"""Training targets pulled toward a cross-fitted teacher (a TP-Transformer's `distill`).

The teacher is `ridge_select`: per task, the ridge of the gripper's positions on the initial
positions of the objects that a greedy forward selection picks on the validation demos (with
λ), fitted on the recorded train demos. A recorded demo's teacher path is that ridge refitted
on the task's other recorded demos with the same objects and λ, so the teacher is as wrong on
it as on a new scene: a teacher that had seen the demo would hand the network its own noise
back. An augmented copy's teacher path is its source demo's, moved by the rigid motion that
maps the source demo onto the copy (its scene's objects and its path, fitted together), so
the teacher turns with the copy as the demonstration does.

The targets' positions become (1 − w)·recorded + w·teacher; their quaternions stay. On a
handful of demos much of each target is the demonstrator's own variation, which no scene
feature predicts; the teacher's path keeps only what the objects explain, so the network's
error moves toward the ridge's. benchmarks/assembly/EXPERIMENTS.md ⁵² measured it for one
member of the assembly ensemble.
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pandas as pd

from schemas.params.baselines import RidgeConfig
from tptraj.data import DemoSet
from tptraj.geometry import FloatArray, quat_rotate, rigid_fit
from tptraj.models.reference import LinearMap, RidgeSelectBaseline, object_features, ridge_fit

XYZ = ["x", "y", "z"]
# largest distance (normalised units, ≈ 1e-4 mm at a 100 mm scale) between a copy's point and
# its source's point moved by the fitted rigid motion: the rotation augmentation is exact up
# to float rounding; anything more is an augmentation the teacher cannot follow
RIGID_TOLERANCE = 1e-6
# recorded demos a task needs for its cross-fitted teacher: each is refitted on the others
MIN_TEACHER_DEMOS = 3


def cross_fitted_ridge_paths(
    recorded: DemoSet, val: DemoSet | None, config: RidgeConfig
) -> dict[str, FloatArray]:
    """Each recorded demo's teacher path (T, 3), keyed by demo_id, in `recorded`'s units; none
    for the demos of a task with fewer than MIN_TEACHER_DEMOS recorded demos (a warning names
    the task).

    recorded: normalised demos, each its own source; val: the validation demos that choose
    the objects and λ (None: every object, config.default_lambda, as `ridge_select` does)."""
    teacher = RidgeSelectBaseline(config).fit(recorded, val, np.random.default_rng(0))
    paths: dict[str, FloatArray] = {}
    for task in recorded.tasks:
        demos = recorded.task(task)
        # left out of two, a demo's ridge is fitted on the other alone, which makes it that
        # demo's path whatever the scene: a teacher that knows no object's effect
        if len(demos) < MIN_TEACHER_DEMOS:
            warnings.warn(
                f"distill: task {task!r} has {len(demos)} recorded train demo(s); the "
                f"cross-fitted teacher needs at least {MIN_TEACHER_DEMOS} (a ridge fitted on "
                "one demo is that demo's path), so its targets stay as recorded",
                stacklevel=2,
            )
            continue
        chosen = teacher.tasks_[task]
        features = object_features(demos, chosen.objects)  # (N, 3·objects)
        positions = demos.trajectory_array()[..., :3]  # (N, T, 3)
        n, steps, _ = positions.shape
        lam = chosen.pose.lam
        for k, demo in enumerate(demos.demo_ids):
            rest = np.arange(n) != k
            fitted = LinearMap(
                lam, *ridge_fit(features[rest], positions[rest].reshape(n - 1, -1), lam)
            )
            paths[demo] = fitted(features[k : k + 1]).reshape(steps, 3)
    return paths


def distilled(train: DemoSet, val: DemoSet | None, weight: float) -> DemoSet:
    """`train` (normalised, recorded demos and their rigid copies, index.source_demo naming
    each copy's demo) with every trajectory's positions moved to
    (1 − weight)·own + weight·teacher (the demos of a task with one recorded demo unchanged:
    see cross_fitted_ridge_paths); quaternions, scenes and index unchanged."""
    if not 0 < weight <= 1:
        raise ValueError(f"distill: expected a weight in (0, 1], got {weight}")
    assert train.trajectories is not None
    source = dict(zip(train.index["demo_id"], train.index["source_demo"], strict=True))
    recorded_ids = train.recorded_ids
    known = set(recorded_ids)
    orphans = sorted(d for d in train.demo_ids if source[d] not in known)
    if orphans:
        raise ValueError(
            f"distill: demo {orphans[0]!r} has source_demo {source[orphans[0]]!r}, which is not "
            "a recorded demo of the training set (expected every copy's source among them)"
        )
    recorded = train.select(recorded_ids)
    teacher = cross_fitted_ridge_paths(recorded, val, RidgeConfig())
    paths = {d: g.sort_values("step") for d, g in train.trajectories.groupby("demo_id")}
    scenes = {d: g.sort_values("individual") for d, g in train.scenes.groupby("demo_id")}

    def points(demo: str) -> FloatArray:
        """What a rigid copy moves (M, 3): the demo's path by step, then its objects by name
        (a path alone can be too straight to fix a rotation)."""
        return np.concatenate(
            [paths[demo][XYZ].to_numpy(np.float64), scenes[demo][XYZ].to_numpy(np.float64)]
        )

    moved = []
    for demo in train.demo_ids:
        origin, rows = source[demo], paths[demo].copy()
        if origin not in teacher:
            moved.append(rows)
            continue
        path = teacher[origin]  # (T, 3)
        if origin != demo:
            names, expected = list(scenes[demo]["individual"]), list(scenes[origin]["individual"])
            if names != expected:
                raise ValueError(
                    f"distill: demo {demo!r} shows objects {names}, its source {origin!r} "
                    f"{expected} (expected the same)"
                )
            q, t, residuals = rigid_fit(points(origin), points(demo))
            if residuals.max() > RIGID_TOLERANCE:
                raise ValueError(
                    f"distill: demo {demo!r} is not a rigid motion of its source {origin!r} "
                    f"(largest residual {residuals.max():.3g}, expected ≤ {RIGID_TOLERANCE}): "
                    "the teacher follows rigid copies only (no start_blend)"
                )
            path = quat_rotate(q, path) + t
        rows[XYZ] = (1 - weight) * rows[XYZ].to_numpy(np.float64) + weight * path
        moved.append(rows)
    trajectories = pd.concat(moved).reindex(train.trajectories.index)
    return replace(train, trajectories=trajectories)
