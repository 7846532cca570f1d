"""The one geometry module: quaternion algebra, transforms and rigid fitting."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from tptraj import geometry as g


def random_quats(rng: np.random.Generator, n: int) -> np.ndarray:
    return Rotation.random(n, random_state=int(rng.integers(1 << 31))).as_quat()


def test_multiply_matches_scipy(rng: np.random.Generator) -> None:
    a, b = random_quats(rng, 50), random_quats(rng, 50)
    ours = g.quat_multiply(a, b)
    ref = (Rotation.from_quat(a) * Rotation.from_quat(b)).as_quat()
    assert np.allclose(g.ndq(ours, ref), 0, atol=1e-12)


def test_rotate_matches_matrix(rng: np.random.Generator) -> None:
    q = random_quats(rng, 20)
    v = rng.normal(size=(20, 3))
    assert np.allclose(g.quat_rotate(q, v), np.einsum("nij,nj->ni", g.quat_to_matrix(q), v))


def test_conjugate_is_inverse(rng: np.random.Generator) -> None:
    q = random_quats(rng, 10)
    ident = g.quat_multiply(q, g.quat_conjugate(q))
    assert np.allclose(g.ndq(ident, [0, 0, 0, 1]), 0, atol=1e-12)


def test_positive_w_picks_one_sign_of_each_rotation(rng: np.random.Generator) -> None:
    q = random_quats(rng, 50)
    flipped = np.where(rng.random((50, 1)) < 0.5, -q, q)
    fixed = g.quat_positive_w(flipped)
    assert np.all(fixed[:, 3] >= 0)
    assert np.allclose(fixed, g.quat_positive_w(-flipped))  # q and -q: one representative
    assert np.allclose(np.abs(np.sum(fixed * q, axis=1)), 1.0)  # the same rotations


def test_sign_free_mean_ignores_the_signs_of_a_widely_spread_set(rng: np.random.Generator) -> None:
    # rotations within ±50° about one axis of a centre rotation of 170° (qw ≈ 0.09), so that
    # both signs of qw occur, a minority of them stored as −q
    axis = np.array([0.3, 0.2, 0.93]) / np.linalg.norm([0.3, 0.2, 0.93])
    centre = g.quat_about_axis(axis, np.deg2rad(170.0))
    angles = np.deg2rad(rng.uniform(-50, 50, 40))
    spread = g.quat_about_axis(axis, angles)
    q = g.quat_multiply(spread, np.broadcast_to(centre, (40, 4)))
    assert np.any(q[:, 3] < 0) and np.any(q[:, 3] > 0)
    signs = np.ones((40, 1))
    signs[rng.choice(40, 12, replace=False)] = -1.0
    mean = g.quat_sign_free_mean(q * signs)
    # about one axis, the chordal mean is the turn by the angles' circular mean
    expected = g.quat_multiply(
        g.quat_about_axis(axis, np.arctan2(np.sin(angles).sum(), np.cos(angles).sum())), centre
    )
    assert g.quat_angle(mean, expected) < 1e-9
    assert np.sum(mean * centre) > 0  # signed as most of the set
    other = np.ones((40, 1))
    other[rng.choice(40, 12, replace=False)] = -1.0
    assert np.allclose(g.quat_sign_free_mean(q * other), mean)  # another minority flipped
    assert np.allclose(g.quat_sign_free_mean(-q * signs), -mean)  # all flipped
    with pytest.raises(ValueError, match=r"expected q of shape \(K ≥ 1, 4\), got \(0, 4\)"):
        g.quat_sign_free_mean(np.zeros((0, 4)))


def test_scalar_first_conversion() -> None:
    assert np.allclose(g.quat_from_scalar_first([0.5, 0.1, 0.2, 0.3]), [0.1, 0.2, 0.3, 0.5])


def test_about_axis_quarter_turn() -> None:
    q = g.quat_about_axis(g.axis_vector("y"), np.pi / 2)
    assert np.allclose(g.quat_rotate(q, [0, 0, 1.0]), [1.0, 0, 0], atol=1e-12)
    assert np.allclose(g.axis_vector("-z"), [0, 0, -1])
    with pytest.raises(ValueError, match="axis: expected one of"):
        g.axis_vector("w")


def test_continuity_keeps_full_turn() -> None:
    angles = np.linspace(0, 2 * np.pi, 73)
    q = g.quat_about_axis(np.array([0, 0, 1.0]), angles)
    flipped = q * np.where(np.arange(73) % 2 == 0, 1, -1)[:, None]
    fixed = g.quat_continuous(flipped)
    assert np.all(np.einsum("ij,ij->i", fixed[1:], fixed[:-1]) > 0)
    assert np.allclose(fixed[-1], -fixed[0])  # a 360° winding ends at −q0: never re-hemisphered


def test_slerp_midpoint_and_ends() -> None:
    z = np.array([0, 0, 1.0])
    q0, q1 = g.quat_about_axis(z, 0.0), g.quat_about_axis(z, 1.0)
    assert np.allclose(g.quat_slerp(q0, q1, 0.5), g.quat_about_axis(z, 0.5))
    assert np.allclose(g.quat_slerp(q0, -q1, 1.0), q1)


def test_mean_of_cluster(rng: np.random.Generator) -> None:
    base = random_quats(rng, 1)[0]
    noise = g.quat_about_axis(np.array([1.0, 0, 0]), rng.normal(0, 0.01, 200))
    samples = g.quat_multiply(noise, base) * rng.choice([-1, 1], 200)[:, None]
    assert g.quat_angle(g.quat_mean(samples), base) < 0.005


def test_ndq_properties(rng: np.random.Generator) -> None:
    q = random_quats(rng, 5)
    assert np.allclose(g.ndq(q, -q), 0)
    assert np.allclose(g.ndq(q, q), 0)
    assert np.all(g.ndq(q, random_quats(rng, 5)) <= np.sqrt(2) + 1e-12)


def test_yaw_about_up() -> None:
    up = g.axis_vector("y")
    for angle in (-2.0, 0.3, 1.5):
        assert g.yaw_about(g.quat_about_axis(up, angle), up) == pytest.approx(
            g.yaw_about(g.quat_about_axis(up, 0.0), up) + angle, abs=1e-12
        )


def test_wrap_angle_turns_the_short_way_and_keeps_in_range_angles(
    rng: np.random.Generator,
) -> None:
    beyond = np.radians([350.0, -350.0, 190.0, -190.0, 360.0, 750.0, -725.0])
    expected = np.radians([-10.0, 10.0, -170.0, 170.0, 0.0, 30.0, -5.0])
    np.testing.assert_allclose(g.wrap_angle(beyond), expected, atol=1e-12)
    within = np.concatenate([rng.uniform(-np.pi, np.pi, 1000), [np.pi, -np.pi, 0.0, 1e-20, -3e-17]])
    assert np.array_equal(g.wrap_angle(within), within)  # bit for bit, not rounded
    assert g.wrap_angle(np.zeros((2, 3))).shape == (2, 3)


def test_transforms_round_trip(rng: np.random.Generator) -> None:
    q = random_quats(rng, 4)
    p = rng.normal(size=(4, 3)) * 100
    m = g.pose_to_matrix(p, q)
    pts = rng.normal(size=(4, 3))
    back = g.apply_transform(g.invert_transform(m), g.apply_transform(m, pts))
    assert np.allclose(back, pts)
    p2, q2 = g.matrix_to_pose(m)
    assert np.allclose(p2, p) and np.allclose(g.ndq(q2, q), 0)


def test_check_rotation_matrix() -> None:
    g.check_rotation_matrix(np.eye(3), "R")
    with pytest.raises(ValueError, match="R: expected det"):
        g.check_rotation_matrix(np.diag([1.0, 1.0, -1.0]), "R")
    with pytest.raises(ValueError, match="orthonormal"):
        g.check_rotation_matrix(np.eye(3) * 1.01, "R")


def test_paired_frame_axes() -> None:
    up = g.axis_vector("y")
    rot = g.paired_frame(np.array([0.0, 5, 0]), np.array([0.0, 9, 3.0]), up)
    assert np.allclose(rot[:, 0], [0, 0, 1]) and np.allclose(rot[:, 2], up)
    assert np.isclose(np.linalg.det(rot), 1.0)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n_visible=st.integers(3, 6))
def test_rigid_fit_exact_on_noise_free(seed: int, n_visible: int) -> None:
    rng = np.random.default_rng(seed)
    template = rng.uniform(-60, 60, size=(6, 3))
    visible = rng.choice(6, n_visible, replace=False)
    if g.collinearity_ratio(template[visible]) <= 0.05:
        return
    q = random_quats(rng, 1)[0]
    t = rng.uniform(-2000, 2000, 3)
    observed = g.quat_rotate(q, template) + t
    q_fit, t_fit, residuals = g.rigid_fit(template[visible], observed[visible])
    assert g.quat_angle(q_fit, q) < 1e-6
    assert np.allclose(t_fit, t, atol=1e-6)
    assert residuals.max() < 1e-6


def test_rigid_fit_rejects_degenerate() -> None:
    line = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]])
    with pytest.raises(g.DegenerateMarkerSet, match="4 visible markers"):
        g.rigid_fit(line, line)
    with pytest.raises(g.DegenerateMarkerSet, match="2 visible markers"):
        g.rigid_fit(line[:2] + np.array([[0.0, 1, 0], [0, 0, 0]]), line[:2])
