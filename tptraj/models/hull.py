"""The affine hull of each task's recorded demonstrations, and predictions projected onto it.

On phase-aligned demonstrations (step t of every demo of a task is the same phase of the
motion), K recorded trajectories of T steps span an affine subspace of R^(T×7) of dimension
≤ K − 1: their mean plus combinations of their deviations from it. A per-step linear model
of the scene (the ridge baselines) predicts inside that hull by construction; a network
trained on rotated copies of the demos does not, and on scenes laid out like the recorded
ones (a fixed jig, the world frame of the demos) the part of its prediction outside the hull
is mostly error. `project` keeps the part inside and `residual` times the part
outside (1: the prediction unchanged; 0: the hull point nearest to it), positions and
quaternions apart, since their units differ. With a `quaternion_weight` w the whole pose is
projected at once, onto the joint hull of [positions, w·quaternions]: one set of demo weights
per prediction explains its positions and its orientation together (as a per-step linear
model's do), so what the network is surer of, mostly its positions, helps choose the rest.

Only recorded demos span the hull (`index.source_demo == demo_id`): rotated copies would
add the rotations back. A demo shorter than its task's longest holds its last pose, and a
request longer than the hull holds the hull's last step, as the mean prior does. Quaternions
are sign-aligned to the per-step mean before they are averaged or projected, and the
projected ones renormalised.

With `windows` W > 1 the demo weights may change along the trajectory: the steps are covered
by W overlapping triangular windows (a partition of unity), each window's part of the
prediction is projected onto the hull of the demos restricted to that window's steps, and
the projections are blended by the windows' weights. A motion's phases (reach, grasp,
transport) depend on different objects, so one set of demo weights for a whole trajectory
is stiffer than the scene's effect; a per-step hull (K points in R^7) would constrain nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tptraj.geometry import quat_hemisphere_of, quat_mean_grouped, quat_normalise

# singular values below this fraction of the largest, or of 1 (normalised poses are O(1)),
# span no direction: round-off, e.g. one demo's deviation from its own mean
RANK_TOLERANCE = 1e-9


@dataclass(frozen=True)
class DemoHull:
    """Per task: the recorded demos' mean trajectory and their deviations from it.

    mean (n_tasks, T, 7) normalised poses; deviations (n_tasks, N, T, 7), zero rows where a
    task has fewer than N recorded demos (a zero row spans nothing); with_orientation
    (n_tasks,) False where no recorded demo of the task has orientation (its quaternions are
    left as predicted).
    """

    mean: np.ndarray
    deviations: np.ndarray
    with_orientation: np.ndarray

    def __post_init__(self) -> None:
        n_tasks, steps, _ = self.mean.shape
        if self.deviations.shape[0] != n_tasks or self.deviations.shape[2:] != (steps, 7):
            raise ValueError(
                f"DemoHull.deviations: expected shape ({n_tasks}, N, {steps}, 7) to match mean "
                f"{self.mean.shape}, got {self.deviations.shape}"
            )
        if self.with_orientation.shape != (n_tasks,):
            raise ValueError(
                f"DemoHull.with_orientation: expected shape ({n_tasks},), got "
                f"{self.with_orientation.shape}"
            )


def fit_hull(
    targets: np.ndarray,
    step_mask: np.ndarray,
    orientation: np.ndarray,
    task: np.ndarray,
    n_tasks: int,
) -> DemoHull:
    """The hull of each task's demos.

    targets (N, T, 7) normalised poses, step_mask (N, T) the valid steps (a prefix of each
    row), orientation (N,) whether a demo's quaternions are real, task (N,) in [0, n_tasks).
    Every task needs at least one demo.
    """
    n, t_max, _ = targets.shape
    counts = np.bincount(task, minlength=n_tasks)
    if len(counts) != n_tasks or np.any(counts == 0):
        raise ValueError(
            f"fit_hull: expected ≥ 1 demo of each of {n_tasks} tasks, got counts {counts.tolist()}"
        )
    held = np.asarray(targets, np.float64).copy()
    lengths = step_mask.sum(1)
    for i in range(n):  # a demo shorter than the hull holds its last pose
        held[i, lengths[i] :] = held[i, lengths[i] - 1]
    mean = np.zeros((n_tasks, t_max, 7))
    mean[..., 6] = 1.0
    deviations = np.zeros((n_tasks, int(counts.max()), t_max, 7))
    with_orientation = np.zeros(n_tasks, bool)
    for k in range(n_tasks):
        rows = held[task == k]  # (N_k, T, 7)
        mean[k, :, :3] = rows[..., :3].mean(0)
        deviations[k, : len(rows), :, :3] = rows[..., :3] - mean[k, :, :3]
        real_q = rows[orientation[task == k]]
        if len(real_q):
            with_orientation[k] = True
            q = real_q[..., 3:].transpose(1, 0, 2).reshape(-1, 4)  # step-major groups
            mean[k, :, 3:] = quat_mean_grouped(q, np.repeat(np.arange(t_max), len(real_q)), t_max)
            aligned = quat_hemisphere_of(real_q[..., 3:], mean[k, :, 3:])
            deviations[k, : len(real_q), :, 3:] = aligned - mean[k, :, 3:]
    return DemoHull(mean, deviations, with_orientation)


def _held(array: np.ndarray, length: int) -> np.ndarray:
    """array (..., T, C) cut or extended (last step held) to (..., length, C)."""
    if length <= array.shape[-2]:
        return array[..., :length, :]
    tail = np.repeat(array[..., -1:, :], length - array.shape[-2], axis=-2)
    return np.concatenate([array, tail], axis=-2)


def _span(deviations: np.ndarray) -> np.ndarray:
    """(rank, D) orthonormal rows spanning the rows of deviations (N, D)."""
    _, singular, directions = np.linalg.svd(deviations, full_matrices=False)
    return directions[singular > RANK_TOLERANCE * max(float(singular[0]), 1.0)]


@dataclass(frozen=True)
class HullBasis:
    """One task's hull at one request length L: mean (L, 7); positions (r, 3L) and
    orientations (r', 4L) orthonormal rows spanning its position and quaternion deviations
    (orientations None where the task has no orientation); with a quaternion_weight w, joint
    (r'', 7L) rows spanning the joint deviations [positions, w·quaternions]. What a projection
    needs, computed once per (task, L)."""

    mean: np.ndarray
    positions: np.ndarray
    orientations: np.ndarray | None
    joint: np.ndarray | None = None
    quaternion_weight: float | None = None


def hull_basis(
    hull: DemoHull, task: int, length: int, quaternion_weight: float | None = None
) -> HullBasis:
    """Task `task`'s hull cut or extended (last step held) to `length` steps."""
    deviations = _held(hull.deviations[task], length)  # (N, L, 7)
    positions = deviations[..., :3].reshape(len(deviations), -1)  # (N, 3L)
    orientations = joint = None
    if hull.with_orientation[task]:
        quats = deviations[..., 3:].reshape(len(deviations), -1)  # (N, 4L)
        orientations = _span(quats)
        if quaternion_weight is not None:
            joint = _span(np.concatenate([positions, quaternion_weight * quats], axis=1))
    return HullBasis(
        _held(hull.mean[task], length),
        _span(positions),
        orientations,
        joint,
        quaternion_weight,
    )


def _inside(points: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """points (B, D) relative to the hull's mean, basis (r, D) orthonormal rows: the part of
    each point inside the span."""
    return points @ basis.T @ basis


def project(
    poses: np.ndarray, basis: HullBasis, position_residual: float, orientation_residual: float
) -> np.ndarray:
    """poses (B, L, 7) normalised predictions of one task projected onto its hull `basis`
    (see the module docstring): the part inside the hull plus the residual times the part
    outside, positions and quaternions each their own residual; returns (B, L, 7), unit
    quaternions."""
    out = np.asarray(poses, np.float64).copy()
    mean = basis.mean
    p = (out[..., :3] - mean[:, :3]).reshape(len(out), -1)  # (B, 3L)
    q = (quat_hemisphere_of(out[..., 3:], mean[:, 3:]) - mean[:, 3:]).reshape(len(out), -1)
    q_inside = None
    if basis.joint is not None and basis.quaternion_weight is not None:
        w = basis.quaternion_weight
        inside = _inside(np.concatenate([p, w * q], axis=1), basis.joint)  # (B, 7L)
        p_inside, q_inside = inside[:, : p.shape[1]], inside[:, p.shape[1] :] / w
    else:
        p_inside = _inside(p, basis.positions)
        if basis.orientations is not None:
            q_inside = _inside(q, basis.orientations)
    moved = p_inside + position_residual * (p - p_inside)
    out[..., :3] = mean[:, :3] + moved.reshape(out[..., :3].shape)
    if q_inside is not None:
        moved = q_inside + orientation_residual * (q - q_inside)
        out[..., 3:] = quat_normalise(mean[:, 3:] + moved.reshape(out[..., 3:].shape))
    return out


def window_weights(length: int, windows: int) -> np.ndarray:
    """(W, length) weights of W = min(windows, length) overlapping triangular windows over the
    steps, centred at evenly spaced steps from the first to the last: every step's weights
    sum to 1; one window of ones for W = 1."""
    if windows < 1:
        raise ValueError(f"window_weights: expected windows ≥ 1, got {windows}")
    count = min(windows, length)
    if count == 1:
        return np.ones((1, length))
    centres = np.linspace(0.0, length - 1.0, count)
    width = centres[1] - centres[0]
    steps = np.arange(length)
    return np.clip(1.0 - np.abs(steps[None, :] - centres[:, None]) / width, 0.0, 1.0)


@dataclass(frozen=True)
class WindowedHullBasis:
    """One task's hull at one request length in time windows: window j covers the steps
    steps[j] (S_j,) with weights[j] (S_j,) > 0 there, and bases[j] spans the recorded demos
    restricted to those steps. One window covering every step with weight 1 is the plain
    hull."""

    steps: tuple[np.ndarray, ...]
    weights: tuple[np.ndarray, ...]
    bases: tuple[HullBasis, ...]


def windowed_hull_basis(
    hull: DemoHull,
    task: int,
    length: int,
    quaternion_weight: float | None = None,
    windows: int = 1,
) -> WindowedHullBasis:
    """Task `task`'s hull cut or extended to `length` steps, in `windows` time windows."""
    weights = window_weights(length, windows)
    if len(weights) == 1:
        whole = np.arange(length)
        return WindowedHullBasis(
            (whole,), (weights[0],), (hull_basis(hull, task, length, quaternion_weight),)
        )
    mean = _held(hull.mean[task], length)  # (L, 7)
    deviations = _held(hull.deviations[task], length)  # (N, L, 7)
    covered = [np.flatnonzero(w > 0) for w in weights]
    bases = tuple(
        hull_basis(
            DemoHull(mean[None, s], deviations[None, :, s], hull.with_orientation[task : task + 1]),
            0,
            len(s),
            quaternion_weight,
        )
        for s in covered
    )
    return WindowedHullBasis(
        tuple(covered), tuple(w[s] for w, s in zip(weights, covered, strict=True)), bases
    )


def project_windowed(
    poses: np.ndarray,
    basis: WindowedHullBasis,
    position_residual: float,
    orientation_residual: float,
) -> np.ndarray:
    """poses (B, L, 7) of one task: each window's steps projected onto its own hull (`project`)
    and the projections blended by the windows' weights, quaternions renormalised; with one
    window, `project` itself. Returns (B, L, 7)."""
    if len(basis.bases) == 1:
        return project(poses, basis.bases[0], position_residual, orientation_residual)
    out = np.zeros(np.shape(poses))
    for steps, weights, window in zip(basis.steps, basis.weights, basis.bases, strict=True):
        moved = project(poses[:, steps], window, position_residual, orientation_residual)
        out[:, steps] += weights[None, :, None] * moved
    # a weighted mean of unit quaternions on one hemisphere (each window's projection is
    # signed toward the same per-step mean), renormalised
    out[..., 3:] = quat_normalise(out[..., 3:])
    return out
