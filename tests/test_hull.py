"""The demos' affine hull (tptraj/models/hull.py): what is inside stays, what is outside is
scaled by the residual weight, quaternions stay unit and sign-free."""

from __future__ import annotations

import numpy as np
import pytest

from tptraj.geometry import quat_about_axis, quat_normalise
from tptraj.models.hull import (
    DemoHull,
    fit_hull,
    hull_basis,
    project,
    project_windowed,
    window_weights,
    windowed_hull_basis,
)

UP = np.array([0.0, 0.0, 1.0])


def demos(n: int, steps: int, rng: np.random.Generator) -> np.ndarray:
    """(n, steps, 7) smooth random poses: positions wander, the yaw turns by a random rate."""
    base = np.cumsum(rng.normal(0.0, 0.05, (n, steps, 3)), axis=1)
    yaw = rng.uniform(-0.5, 0.5, (n, 1)) * np.linspace(0.0, 1.0, steps)
    return np.concatenate([base, quat_about_axis(UP, yaw)], axis=-1)


def one_task_hull(poses: np.ndarray) -> DemoHull:
    n, steps, _ = poses.shape
    return fit_hull(poses, np.ones((n, steps), bool), np.ones(n, bool), np.zeros(n, np.int64), 1)


def projected(
    poses: np.ndarray, hull: DemoHull, task: int, position_residual: float, orientation: float
) -> np.ndarray:
    return project(poses, hull_basis(hull, task, poses.shape[1]), position_residual, orientation)


def test_a_combination_of_the_demos_is_inside_and_left_alone() -> None:
    poses = demos(5, 20, np.random.default_rng(0))
    hull = one_task_hull(poses)
    w = np.array([0.5, -0.2, 0.3, 0.6, -0.2])  # affine: sums to 1
    point = np.einsum("n,nti->ti", w, poses[..., :3])
    pred = np.concatenate([point, poses[1, :, 3:]], axis=-1)[None]
    out = projected(pred, hull, 0, 0.0, 0.0)
    np.testing.assert_allclose(out[0, :, :3], point, atol=1e-12)
    # a recorded demo's quaternions are in the quaternion hull; −q is the same rotation
    flipped = pred.copy()
    flipped[..., 3:] *= -1.0
    again = projected(flipped, hull, 0, 0.0, 0.0)
    np.testing.assert_allclose(
        np.abs(np.sum(again[0, :, 3:] * poses[1, :, 3:], -1)), 1.0, atol=1e-12
    )


@pytest.mark.parametrize("residual", [0.0, 0.25, 1.0])
def test_the_part_outside_the_hull_is_scaled_by_the_residual_weight(residual: float) -> None:
    rng = np.random.default_rng(1)
    poses = demos(4, 15, rng)
    hull = one_task_hull(poses)
    inside = poses[:, :, :3].mean(0) + 0.7 * (poses[2, :, :3] - poses[:, :, :3].mean(0))
    span = (poses[..., :3] - poses[..., :3].mean(0)).reshape(4, -1)
    normal = rng.normal(size=span.shape[1])
    normal -= np.linalg.lstsq(span.T, normal, rcond=None)[0] @ span  # orthogonal to the span
    pred = np.concatenate([inside + normal.reshape(15, 3), poses[0, :, 3:]], axis=-1)[None]
    out = projected(pred, hull, 0, residual, 1.0)
    np.testing.assert_allclose(out[0, :, :3], inside + residual * normal.reshape(15, 3), atol=1e-10)
    np.testing.assert_allclose(out[0, :, 3:], pred[0, :, 3:], atol=1e-12)  # residual 1


def test_projected_quaternions_are_unit_and_closer_to_the_demos() -> None:
    rng = np.random.default_rng(2)
    poses = demos(6, 25, rng)
    hull = one_task_hull(poses)
    noisy = poses[3].copy()
    noisy[:, 3:] = quat_normalise(noisy[:, 3:] + rng.normal(0.0, 0.05, (25, 4)))
    out = projected(noisy[None], hull, 0, 1.0, 0.0)[0]
    np.testing.assert_allclose(np.linalg.norm(out[:, 3:], axis=-1), 1.0, atol=1e-12)
    before = np.linalg.norm(noisy[:, 3:] - poses[3, :, 3:])
    assert np.linalg.norm(out[:, 3:] - poses[3, :, 3:]) < 0.5 * before


def test_tasks_lengths_and_missing_orientation() -> None:
    rng = np.random.default_rng(3)
    a, b = demos(3, 12, rng), demos(2, 12, rng)
    targets = np.concatenate([a, b])
    mask = np.ones((5, 12), bool)
    mask[4, 8:] = False  # a shorter demo of task 1 holds its last pose
    hull = fit_hull(targets, mask, np.array([1, 1, 1, 0, 0], bool), np.array([0, 0, 0, 1, 1]), 2)
    assert hull.deviations.shape == (2, 3, 12, 7)
    assert hull.with_orientation.tolist() == [True, False]
    held = targets[4].copy()
    held[8:] = held[7]
    np.testing.assert_allclose(hull.mean[1, :, :3], (targets[3, :, :3] + held[:, :3]) / 2)
    # task 1 has no orientation: its predicted quaternions are left as they are
    pred = np.concatenate([targets[3:4, :, :3], quat_about_axis(UP, np.full((1, 12), 2.0))], -1)
    out = projected(pred, hull, 1, 0.0, 0.0)
    np.testing.assert_allclose(out[..., 3:], pred[..., 3:])
    # ... also with a quaternion weight, whose positions are then projected on their own
    joint = project(pred, hull_basis(hull, 1, 12, 2.0), 0.0, 0.0)
    np.testing.assert_allclose(joint, out, atol=1e-12)
    # a request longer than the hull holds its last step; a shorter one uses the first steps
    long = np.concatenate([a[:1], np.repeat(a[:1, -1:], 6, axis=1)], axis=1)
    out = projected(long, hull, 0, 0.0, 0.0)
    np.testing.assert_allclose(out, long, atol=1e-12)
    short = projected(a[1:2, :5], hull, 0, 0.0, 0.0)
    np.testing.assert_allclose(short, a[1:2, :5], atol=1e-12)


def test_a_single_demo_is_the_whole_hull_and_a_missing_task_is_refused() -> None:
    poses = demos(1, 10, np.random.default_rng(4))
    hull = one_task_hull(poses)
    other = demos(1, 10, np.random.default_rng(5))
    out = projected(other, hull, 0, 0.0, 0.0)
    np.testing.assert_allclose(out, poses, atol=1e-12)
    with pytest.raises(ValueError, match=r"≥ 1 demo of each of 2 tasks, got counts \[1, 0\]"):
        fit_hull(poses, np.ones((1, 10), bool), np.ones(1, bool), np.zeros(1, np.int64), 2)


def test_a_quaternion_weight_lets_the_positions_choose_the_orientation() -> None:
    rng = np.random.default_rng(7)
    poses = demos(5, 20, rng)
    # orientations that vary in every component, so each demo's are far from the others'
    poses[..., 3:] = quat_normalise(poses[..., 3:] + rng.normal(0.0, 0.3, (5, 20, 4)))
    hull = one_task_hull(poses)
    pred = poses[2].copy()  # demo 2's positions, its orientation noisy
    pred[:, 3:] = quat_normalise(pred[:, 3:] + rng.normal(0.0, 0.05, (20, 4)))

    def quats(weight: float | None, residual: float = 0.0) -> np.ndarray:
        basis = hull_basis(hull, 0, 20, weight)
        return project(pred[None], basis, 0.0, residual)[0, :, 3:]

    def error(q: np.ndarray) -> float:
        return float(np.abs(np.abs(np.sum(q * poses[2, :, 3:], -1)) - 1.0).max())

    # a small weight: the demo weights come from the positions, which single out demo 2
    assert error(quats(1e-4)) < 1e-6
    assert error(quats(None)) > 1e-4  # its own hull holds other orientations close to the noise
    # a large one: the quaternions choose for themselves, as on their own hull
    np.testing.assert_allclose(quats(1e4), quats(None), atol=1e-6)
    np.testing.assert_allclose(quats(1.0, residual=1.0), pred[:, 3:], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(quats(3.0), axis=-1), 1.0, atol=1e-12)
    # one set of demo weights for the whole pose: a recorded demo is in the joint hull
    again = project(poses[2][None], hull_basis(hull, 0, 20, 3.0), 0.0, 0.0)[0]
    np.testing.assert_allclose(again[:, :3], poses[2, :, :3], atol=1e-10)
    assert error(again[:, 3:]) < 1e-10


def test_time_windows_are_a_partition_of_unity() -> None:
    weights = window_weights(21, 3)
    assert weights.shape == (3, 21)
    np.testing.assert_allclose(weights.sum(0), 1.0, atol=1e-12)
    # centred on the first, middle and last steps; each window reaches its neighbours' centres
    assert weights[:, [0, 10, 20]].tolist() == np.eye(3).tolist()
    assert np.flatnonzero(weights[0]).tolist() == list(range(10))
    assert np.flatnonzero(weights[2]).tolist() == list(range(11, 21))
    assert window_weights(2, 5).shape == (2, 2)  # no more windows than steps
    np.testing.assert_array_equal(window_weights(7, 1), np.ones((1, 7)))
    with pytest.raises(ValueError, match="expected windows ≥ 1, got 0"):
        window_weights(7, 0)


def windowed(poses: np.ndarray, hull: DemoHull, windows: int, residual: float) -> np.ndarray:
    basis = windowed_hull_basis(hull, 0, poses.shape[1], 2.0, windows)
    return project_windowed(poses, basis, residual, residual)


def test_one_window_is_the_plain_projection_and_a_combination_stays_in_every_window() -> None:
    rng = np.random.default_rng(8)
    poses = demos(5, 30, rng)
    hull = one_task_hull(poses)
    noisy = poses[1:2] + np.concatenate([rng.normal(0, 0.05, (1, 30, 3)), np.zeros((1, 30, 4))], -1)
    noisy[..., 3:] = quat_normalise(noisy[..., 3:] + rng.normal(0.0, 0.05, (1, 30, 4)))
    plain = project(noisy, hull_basis(hull, 0, 30, 2.0), 0.25, 0.25)
    np.testing.assert_array_equal(windowed(noisy, hull, 1, 0.25), plain)
    # a recorded demo (one set of demo weights for the whole pose) is inside every window's hull
    out = windowed(poses[3:4], hull, 4, 0.0)
    np.testing.assert_allclose(out[..., :3], poses[3:4, :, :3], atol=1e-10)
    cosine = np.abs(np.sum(out[..., 3:] * poses[3:4, :, 3:], -1))
    np.testing.assert_allclose(cosine, 1.0, atol=1e-10)
    np.testing.assert_allclose(windowed(noisy, hull, 3, 1.0), noisy, atol=1e-12)  # residual 1
    np.testing.assert_allclose(np.linalg.norm(windowed(noisy, hull, 3, 0.0)[..., 3:], axis=-1), 1.0)


def test_windows_follow_demo_weights_that_change_along_the_trajectory() -> None:
    rng = np.random.default_rng(9)
    poses = demos(6, 41, rng)
    hull = one_task_hull(poses)
    # demo 0 until the middle step, demo 5 after it: with three windows (centred on steps 0,
    # 20, 40) the first and last windows hold one demo each, and only the middle one must
    # compromise; one set of weights for the whole trajectory must compromise everywhere
    switch = (np.arange(41) >= 20)[:, None]
    truth = np.where(switch, poses[5, :, :3], poses[0, :, :3])
    pred = np.concatenate([truth, poses[0, :, 3:]], -1)[None]

    def error(windows: int) -> float:
        basis = windowed_hull_basis(hull, 0, 41, None, windows)
        return float(np.linalg.norm(project_windowed(pred, basis, 0.0, 0.0)[0, :, :3] - truth))

    assert error(1) > 0.1
    assert error(3) < 0.8 * error(1)  # 1.01 against 1.36
    assert error(5) < error(3)  # narrower windows, closer still (0.80)
