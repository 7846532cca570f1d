"""augment: rigid copies of the whole scene about the vertical, as specified and seeded."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps
from scipy.spatial.transform import Rotation

from schemas.contract import validate_frame
from schemas.demos import IndexRow, SceneRow, TrajectoryRow
from schemas.params.prep import AugmentParams
from tptraj.data import DemoSet
from tptraj.geometry import axis_vector, ndq, quat_about_axis, quat_conjugate, quat_multiply
from tptraj.prep.augment import augment_demos
from tptraj.prep.normalise import normalise_demos

from .test_prep_synth import make_demos

XYZ = ["x", "y", "z"]
Q = ["qx", "qy", "qz", "qw"]


def train_demos(
    rng: np.random.Generator, tasks: dict[str, int], position_only: tuple[str, ...] = ()
) -> DemoSet:
    demos, _ = make_demos(rng, tasks, position_only=position_only)
    split = np.where(np.arange(len(demos)) % 3 == 2, "val", "train")
    return normalise_demos(replace(demos, index=demos.index.assign(split=split)))[0]


class Arrays:
    """Per demo: gripper positions (T, 3) and quaternions (T, 4), object positions (K, 3)."""

    def __init__(self, demos: DemoSet) -> None:
        assert demos.trajectories is not None
        self.scene = {
            str(k): v.sort_values("individual") for k, v in demos.scenes.groupby("demo_id")
        }
        traj = demos.trajectories
        cut = np.flatnonzero(traj["step"].to_numpy() == 0)[1:]
        ids = traj["demo_id"].to_numpy()[np.r_[0, cut]]
        self.g = dict(zip(ids, np.split(traj[XYZ].to_numpy(), cut), strict=True))
        self.q = dict(zip(ids, np.split(traj[Q].to_numpy(), cut), strict=True))
        self.o = {k: v[XYZ].to_numpy() for k, v in self.scene.items()}

    def __call__(self, demo_id: object) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.g[str(demo_id)], self.q[str(demo_id)], self.o[str(demo_id)]


def test_none_is_a_pass_through(rng: np.random.Generator) -> None:
    demos = train_demos(rng, {"a": 6})
    for params in (AugmentParams(method="none", copies=5), AugmentParams(copies=0)):
        out = augment_demos(demos, params, "y", np.random.default_rng(0))
        train = demos.split("train")
        pd.testing.assert_frame_equal(out.index, train.index)
        pd.testing.assert_frame_equal(out.scenes, train.scenes)
        assert out.trajectories is not None and train.trajectories is not None
        pd.testing.assert_frame_equal(out.trajectories, train.trajectories)
        assert out.stats == demos.stats


def test_recorded_ids_are_the_demos_the_copies_come_from(rng: np.random.Generator) -> None:
    demos = train_demos(rng, {"a": 4, "b": 3})
    out = augment_demos(demos, AugmentParams(copies=3), "y", np.random.default_rng(2))
    train = demos.split("train")
    assert out.recorded_ids == train.demo_ids == train.recorded_ids
    assert train.is_recorded.all() and out.is_recorded.sum() == len(train)
    copies = out.index[~out.is_recorded]
    assert len(copies) == 3 * len(train)
    assert set(copies["source_demo"]) == set(train.demo_ids)


@pytest.mark.parametrize("up_axis", ["y", "-z"])
def test_copies_are_rigid_motions_of_their_source(rng: np.random.Generator, up_axis: str) -> None:
    demos = train_demos(rng, {"a": 6, "b": 3}, position_only=("b",))
    out = augment_demos(demos, AugmentParams(copies=4), up_axis, np.random.default_rng(1))
    validate_frame(out.index, IndexRow)
    validate_frame(out.scenes, SceneRow)
    assert out.trajectories is not None
    validate_frame(out.trajectories, TrajectoryRow)
    train = demos.split("train")
    assert set(out.index["split"]) == {"train"} and len(out) == 5 * len(train)
    copies = out.index[out.index["source"] == "augment"]
    assert (copies.groupby("source_demo").size() == 4).all()
    assert set(copies["source_demo"]) == set(train.demo_ids)
    up = axis_vector(up_axis)
    points_and_quats = Arrays(out)
    for row in copies.itertuples():
        g0, q0, o0 = points_and_quats(row.source_demo)
        g1, q1, o1 = points_and_quats(row.demo_id)
        pts0, pts1 = np.vstack([g0, o0]), np.vstack([g1, o1])
        d0 = np.linalg.norm(pts0[:, None] - pts0[None], axis=-1)
        d1 = np.linalg.norm(pts1[:, None] - pts1[None], axis=-1)
        np.testing.assert_allclose(d1, d0, atol=1e-6)
        # heights along the up axis are unchanged: the rotation is about the vertical
        np.testing.assert_allclose(pts1 @ up, pts0 @ up, atol=1e-6)
        np.testing.assert_allclose(np.linalg.norm(q1, axis=1), 1.0, atol=1e-6)
        s0 = points_and_quats.scene[str(row.source_demo)]
        s1 = points_and_quats.scene[str(row.demo_id)]
        known = s0["has_orientation"].to_numpy()
        qo0, qo1 = s0[Q].to_numpy(), s1[Q].to_numpy()
        np.testing.assert_array_equal(qo1[~known], np.tile([0, 0, 0, 1.0], ((~known).sum(), 1)))
        if row.has_orientation:
            for k in np.flatnonzero(known):  # object-relative gripper orientation kept
                rel0 = quat_multiply(quat_conjugate(qo0[k]), q0)
                rel1 = quat_multiply(quat_conjugate(qo1[k]), q1)
                assert ndq(rel1, rel0).max() < 1e-6
        else:
            np.testing.assert_array_equal(q1, np.tile([0, 0, 0, 1.0], (len(q1), 1)))


def recover_draws(out: DemoSet, up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(step fractions p / (T − 1), signed angles θ) of every copy, from geometry alone: the
    pivot is the one trajectory step that does not move; θ the turn of the other points."""
    fractions, angles = [], []
    points_and_quats = Arrays(out)
    for row in out.index[out.index["source"] == "augment"].itertuples():
        g0, _, o0 = points_and_quats(row.source_demo)
        g1, _, o1 = points_and_quats(row.demo_id)
        p = int(np.argmin(np.linalg.norm(g1 - g0, axis=1)))
        fractions.append(p / (len(g0) - 1))
        v0 = o0[0] - g0[p]
        v1 = o1[0] - g0[p]
        v0, v1 = v0 - (v0 @ up) * up, v1 - (v1 @ up) * up
        angles.append(np.arctan2(np.cross(v0, v1) @ up, v0 @ v1))
    return np.asarray(fractions), np.asarray(angles)


def test_angle_and_point_distributions(rng: np.random.Generator) -> None:
    demos = train_demos(rng, {"a": 3})
    up = axis_vector("y")
    params = AugmentParams(copies=300, angle_min_deg=-30.0, angle_max_deg=30.0, seed=3)
    out = augment_demos(demos, params, "y", np.random.default_rng(params.seed))
    fractions, angles = recover_draws(out, up)
    deg = np.rad2deg(angles)
    assert deg.min() >= -30.0 - 1e-6 and deg.max() < 30.0 + 1e-6
    assert sps.kstest(deg, sps.uniform(loc=-30, scale=60).cdf).pvalue > 1e-3
    counts, _ = np.histogram(fractions, bins=5, range=(0, 1))
    assert sps.chisquare(counts).pvalue > 1e-3

    full = augment_demos(demos, AugmentParams(copies=300), "y", np.random.default_rng(4))
    _, angles = recover_draws(full, up)
    assert (
        sps.kstest(np.mod(np.rad2deg(angles), 360.0), sps.uniform(loc=0, scale=360).cdf).pvalue
        > 1e-3
    )


def test_augment_is_seeded(rng: np.random.Generator) -> None:
    demos = train_demos(rng, {"a": 3})
    a = augment_demos(demos, AugmentParams(copies=2), "y", np.random.default_rng(9))
    b = augment_demos(demos, AugmentParams(copies=2), "y", np.random.default_rng(9))
    c = augment_demos(demos, AugmentParams(copies=2), "y", np.random.default_rng(10))
    assert a.trajectories is not None and b.trajectories is not None
    assert c.trajectories is not None
    pd.testing.assert_frame_equal(a.trajectories, b.trajectories)
    assert not np.allclose(a.trajectories[XYZ], c.trajectories[XYZ])


def test_params_reject_an_empty_angle_range() -> None:
    with pytest.raises(ValueError, match="angle_max_deg > angle_min_deg"):
        AugmentParams(angle_min_deg=10, angle_max_deg=10)


def variant_and_thesis(
    rng: np.random.Generator,
    copies: int,
    range_deg: tuple[float, float] = (-30.0, 30.0),
    **variant: object,
) -> tuple[DemoSet, DemoSet]:
    """The same demos augmented (angles in range_deg about y, same draws) with `variant` set,
    and without."""
    demos = train_demos(rng, {"a": 3})
    base = AugmentParams(copies=copies, angle_min_deg=range_deg[0], angle_max_deg=range_deg[1])
    changed = augment_demos(demos, base.model_copy(update=variant), "y", np.random.default_rng(5))
    return changed, augment_demos(demos, base, "y", np.random.default_rng(5))


def test_start_pivot_keeps_the_start_pose_and_draws_the_same_angles(
    rng: np.random.Generator,
) -> None:
    up = axis_vector("y")
    start, thesis = variant_and_thesis(rng, 40, pivot="start")
    fractions, angles = recover_draws(start, up)
    assert np.all(fractions == 0.0)
    _, thesis_angles = recover_draws(thesis, up)
    assert np.allclose(angles, thesis_angles, atol=1e-9)
    arrays = Arrays(start)
    copies = start.index[start.index["source"] == "augment"]
    for row, angle in zip(copies.itertuples(), angles, strict=True):
        g0, q0, _ = arrays(row.source_demo)
        g1, q1, _ = arrays(row.demo_id)
        assert np.abs(g1[0] - g0[0]).max() < 1e-12  # the start position does not move
        # ... but the start orientation turns with the scene
        assert ndq(q1[0], quat_multiply(quat_about_axis(up, angle), q0[0])) < 1e-9


def test_keep_gripper_orientation_moves_positions_but_not_the_gripper_quaternions(
    rng: np.random.Generator,
) -> None:
    up = axis_vector("y")
    keep, thesis = variant_and_thesis(rng, 20, gripper_orientation="keep")
    _, angles = recover_draws(keep, up)
    kept, turned = Arrays(keep), Arrays(thesis)
    copies = keep.index[keep.index["source"] == "augment"]
    for row, angle in zip(copies.itertuples(), angles, strict=True):
        g0, q0, _ = kept(row.source_demo)
        g1, q1, o1 = kept(row.demo_id)
        g2, q2, o2 = turned(row.demo_id)
        assert np.allclose(g1, g2, atol=1e-12)  # the same positions as the thesis copy
        assert np.allclose(o1, o2, atol=1e-12)  # and the same objects
        assert np.abs(q1 - q0).max() < 1e-12  # the gripper's quaternions are the recorded ones
        assert np.abs(g1 - g0).max() > 1e-6  # while its positions moved
        assert abs(angle) > 1e-3 and ndq(q2[0], q0[0]) > 1e-4  # which the thesis copy turns


@pytest.mark.parametrize("range_deg", [(-30.0, 30.0), (-60.0, 60.0), (0.0, 360.0)])
def test_start_blend_leaves_from_the_recorded_start_and_turns_in_by_half_a_cosine(
    rng: np.random.Generator, range_deg: tuple[float, float]
) -> None:
    up = axis_vector("y")
    blend, thesis = variant_and_thesis(rng, 20, range_deg, start_blend=0.4)
    # θ in (−180°, 180°] from geometry alone, so the gripper is expected to turn the short way
    fractions, angles = recover_draws(thesis, up)
    # the draws span the range, so a wider one does test larger turns
    assert np.degrees(np.abs(angles).max()) > 0.6 * min(max(np.abs(range_deg)), 180.0)
    blended, rigid = Arrays(blend), Arrays(thesis)
    copies = blend.index[blend.index["source"] == "augment"]
    n_inside = 0
    for row, fraction, angle in zip(copies.itertuples(), fractions, angles, strict=True):
        g0, q0, _ = blended(row.source_demo)
        g1, q1, o1 = blended(row.demo_id)
        g2, q2, o2 = rigid(row.demo_id)
        assert np.allclose(o1, o2, atol=1e-12)  # the objects turn by the full angle
        assert np.abs(g1[0] - g0[0]).max() < 1e-12 and ndq(q1[0], q0[0]) < 1e-12
        last = len(g0) - 1
        ramp_end = 0.4 * last
        pivot = g0[round(fraction * last)]
        for t in range(len(g0)):
            share = 0.5 - 0.5 * np.cos(np.pi * min(t / ramp_end, 1.0))
            turn = Rotation.from_rotvec(up * angle * share)
            assert np.allclose(g1[t], turn.apply(g0[t] - pivot) + pivot, atol=1e-9)
            expected_q = (turn * Rotation.from_quat(q0[t])).as_quat()  # scipy: x, y, z, w
            assert ndq(q1[t], expected_q) < 1e-9
            if t >= ramp_end:  # past the ramp: the thesis's rigid copy
                assert np.allclose(g1[t], g2[t], atol=1e-9) and ndq(q1[t], q2[t]) < 1e-9
            elif t > 0 and abs(angle) > 1e-2:
                n_inside += np.abs(g1[t] - g2[t]).max() > 1e-6
    assert n_inside > 0  # the ramp moved some points off the rigid copy


def test_start_blend_is_a_fraction() -> None:
    with pytest.raises(ValueError, match="start_blend"):
        AugmentParams(start_blend=1.5)
