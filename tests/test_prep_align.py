"""align: reference choice, output on the reference timeline, ratio handling, report."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from schemas.params.prep import AlignParams
from schemas.prep_reports import AlignReport
from tptraj.data import POSE, DemoSet
from tptraj.geometry import quat_mean_grouped, quat_normalise
from tptraj.prep.align import align_demos, choose_reference, resample, warp_onto_reference

from .test_prep_synth import make_demos


def with_train_split(demos: DemoSet) -> DemoSet:
    return replace(demos, index=demos.index.assign(split="train"))


def test_reference_is_the_median_length_demo() -> None:
    idx = pd.DataFrame({"demo_id": ["a", "b", "c", "d"], "n_steps": [50, 10, 30, 30]})
    assert choose_reference(idx) == "c"  # lengths 10, 30, 30, 50: lower median, ties by id
    assert choose_reference(idx.iloc[:3]) == "c"


def test_every_demo_lands_on_the_reference_timeline(rng: np.random.Generator) -> None:
    demos, _ = make_demos(rng, {"a": 6, "b": 5}, position_only=("b",))
    demos = with_train_split(demos)
    aligned, report = align_demos(demos, AlignParams())
    AlignReport.model_validate(report)
    assert aligned.trajectories is not None and demos.trajectories is not None
    for task in ("a", "b"):
        ref = report["tasks"][task]["reference"]
        n_ref = len(demos.select([ref]).trajectories)  # type: ignore[arg-type]
        rows = aligned.index[aligned.index["task"] == task]
        assert (rows["n_steps"] == n_ref).all() and len(rows) == len(demos.task(task))
        # the reference aligned to itself is itself
        got = aligned.trajectories[aligned.trajectories["demo_id"] == ref]
        want = demos.trajectories[demos.trajectories["demo_id"] == ref]
        np.testing.assert_allclose(got[POSE].to_numpy(), want[POSE].to_numpy(), atol=1e-12)
        np.testing.assert_array_equal(got["t"].to_numpy(), want["t"].to_numpy())
    q = aligned.trajectories[["qx", "qy", "qz", "qw"]].to_numpy()
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    for demo_id, traj in aligned.trajectories.groupby("demo_id"):
        qd = traj[["qx", "qy", "qz", "qw"]].to_numpy()
        assert np.all(np.einsum("ij,ij->i", qd[1:], qd[:-1]) > 0), demo_id  # sign-continuous
        if str(demo_id).startswith("b_"):
            np.testing.assert_array_equal(qd, np.tile([0.0, 0.0, 0.0, 1.0], (len(qd), 1)))
    pd.testing.assert_frame_equal(aligned.scenes, demos.scenes)
    assert {d["demo_id"] for d in report["demos"]} == set(demos.demo_ids)


def test_a_time_stretched_copy_is_mapped_back_onto_the_reference(rng: np.random.Generator) -> None:
    demos, _ = make_demos(rng, {"a": 3}, n_range=(60, 60))
    demos = with_train_split(demos)
    assert demos.trajectories is not None
    ref_id = "a_001"  # all have length 60: the lower median by id
    ref = demos.trajectories[demos.trajectories["demo_id"] == ref_id]
    slow = resample(ref[POSE].to_numpy(), 90)
    frame = pd.DataFrame(slow, columns=POSE)
    frame.insert(0, "t", np.arange(90) / 12.5)
    frame.insert(0, "step", np.arange(90))
    frame.insert(0, "demo_id", "a_slow")
    idx = pd.concat(
        [
            demos.index,
            demos.index.iloc[[0]].assign(
                demo_id="a_slow", source_demo="a_slow", n_steps=90, split="val"
            ),
        ],
        ignore_index=True,
    )
    scenes = pd.concat(
        [demos.scenes, demos.scenes[demos.scenes["demo_id"] == "a_000"].assign(demo_id="a_slow")],
        ignore_index=True,
    )
    both = DemoSet(
        index=idx,
        scenes=scenes,
        trajectories=pd.concat([demos.trajectories, frame], ignore_index=True),
    )
    aligned, report = align_demos(both, AlignParams())
    assert report["tasks"]["a"]["reference"] == ref_id
    assert aligned.trajectories is not None
    got = aligned.trajectories[aligned.trajectories["demo_id"] == "a_slow"]
    err = np.linalg.norm(got[["x", "y", "z"]].to_numpy() - ref[["x", "y", "z"]].to_numpy(), axis=1)
    step = np.linalg.norm(np.diff(ref[["x", "y", "z"]].to_numpy(), axis=0), axis=1)
    assert err.mean() < 0.25 * step.mean()  # within a quarter of a step on average


def test_ratio_above_two_is_dropped_or_resampled(rng: np.random.Generator) -> None:
    demos, _ = make_demos(rng, {"a": 5}, n_range=(40, 44))
    demos = with_train_split(demos)
    assert demos.trajectories is not None
    traj = demos.trajectories
    long_id = "a_004"
    long = resample(traj.loc[traj["demo_id"] == long_id, POSE].to_numpy(), 100)
    frame = pd.DataFrame(long, columns=POSE)
    frame.insert(0, "t", np.arange(100) / 12.5)
    frame.insert(0, "step", np.arange(100))
    frame.insert(0, "demo_id", long_id)
    idx = demos.index.copy()
    idx.loc[idx["demo_id"] == long_id, "n_steps"] = 100
    demos = DemoSet(
        index=idx,
        scenes=demos.scenes,
        trajectories=pd.concat([traj[traj["demo_id"] != long_id], frame], ignore_index=True),
    )

    aligned, report = align_demos(demos, AlignParams(on_ratio="drop"))
    AlignReport.model_validate(report)
    assert [d["demo_id"] for d in report["dropped"]] == [long_id]
    assert "duration ratio" in report["dropped"][0]["reason"]
    assert report["dropped"][0]["ratio"] > 2
    assert long_id not in aligned.demo_ids and len(aligned) == 4
    assert long_id not in set(aligned.scenes["demo_id"])

    kept, report = align_demos(demos, AlignParams(on_ratio="resample"))
    assert report["dropped"] == [] and long_id in kept.demo_ids
    assert next(d for d in report["demos"] if d["demo_id"] == long_id)["resampled"]


def test_warp_averages_positions_and_quaternions() -> None:
    poses = np.zeros((4, 7))
    poses[:, 0] = [0.0, 1.0, 2.0, 4.0]
    q = quat_normalise(np.array([[0, 0, 0, 1.0], [0, 0, 0.1, 1], [0, 0, 0.2, 1], [0, 0, 0.3, 1]]))
    poses[:, 3:] = q
    poses[2, 3:] *= -1  # a sign flip inside a group must not cancel the average
    ii = np.array([0, 1, 1, 2])
    jj = np.array([0, 1, 2, 3])
    out = warp_onto_reference(poses, ii, jj, 3, True)
    np.testing.assert_allclose(out[:, 0], [0.0, 1.5, 4.0])
    np.testing.assert_allclose(out[1, 3:], quat_mean_grouped(q[[1, 2]], np.array([0, 0]), 1)[0])
    assert np.all(np.einsum("ij,ij->i", out[1:, 3:], out[:-1, 3:]) > 0)
    with pytest.raises(ValueError, match="every label"):
        quat_mean_grouped(q, np.array([0, 0, 2, 2]), 3)


def test_method_none_passes_phase_aligned_data_through(rng: np.random.Generator) -> None:
    demos, _ = make_demos(rng, {"a": 4}, n_range=(30, 30))
    demos = with_train_split(demos)
    assert demos.trajectories is not None
    traj = demos.trajectories.copy()
    traj.loc[traj["step"] == 5, "t"] = traj.loc[traj["step"] == 4, "t"].to_numpy()  # dt = 0
    repeated = replace(demos, trajectories=traj)
    with pytest.raises(
        ValueError,
        match=r"align: reference 'a_001': times must increase; "
        r"step 5",
    ):
        align_demos(repeated, AlignParams())
    out, report = align_demos(repeated, AlignParams(method="none"))
    AlignReport.model_validate(report)
    assert out.trajectories is not None
    pd.testing.assert_frame_equal(out.trajectories, traj)
    assert report["n_aligned"] == 4 and report["method"] == "none"
    uneven, _ = make_demos(rng, {"a": 3}, n_range=(30, 40))
    with pytest.raises(ValueError, match="without DTW every demo of a task must have the same"):
        align_demos(with_train_split(uneven), AlignParams(method="none"))
