"""benchmarks/assembly/val_sweep.py's extra training sets: the ridge-consistent jitter (copies
move as the ridge says), the horizontal shifts and the object-heading frame."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from dataclasses import replace
from pathlib import Path
from types import ModuleType

import numpy as np
import pandas as pd
import pytest

from schemas.params.prep import AugmentParams
from tptraj.data import DemoSet
from tptraj.models.reference import RidgeBaseline
from tptraj.prep.augment import augment_demos
from tptraj.prep.normalise import normalise_demos

from .test_prep_synth import make_demos

XYZ = ["x", "y", "z"]
SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "assembly" / "val_sweep.py"


def _val_sweep() -> ModuleType:
    spec = importlib.util.spec_from_file_location("val_sweep", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def aligned_demos(rng: np.random.Generator, tasks: dict[str, int]) -> DemoSet:
    """Normalised demos of one length per task (as the ridge needs), every third one val."""
    demos, _ = make_demos(rng, tasks, n_range=(60, 60))
    split = np.where(np.arange(len(demos)) % 3 == 2, "val", "train")
    return normalise_demos(replace(demos, index=demos.index.assign(split=split)))[0]


def test_ridge_jitter_moves_paths_by_the_ridges_answer_to_the_moved_scene() -> None:
    demos = aligned_demos(np.random.default_rng(3), {"a": 12, "b": 9})
    # a zero-width angle range: the rotation is the identity, so the jitter alone is seen
    aug = AugmentParams(copies=3, angle_min_deg=0.0, angle_max_deg=1e-9)
    out = _val_sweep().ridge_jittered(demos, aug, "y", np.random.default_rng(0), 0.5)
    train = demos.split("train")
    assert len(out) == len(train) * (1 + aug.copies)
    copies = out.index[out.index["source"] == "augment"]
    assert sorted(set(copies["source_demo"])) == sorted(train.demo_ids)
    ridge = RidgeBaseline().fit(train, demos.split("val"), np.random.default_rng(0))
    sources = ridge.predict(train.without_trajectories()).set_index(["demo_id", "step"])
    moved = ridge.predict(out.select(list(copies["demo_id"])).without_trajectories())
    assert out.trajectories is not None and train.trajectories is not None
    truth = out.trajectories.set_index(["demo_id", "step"])
    recorded = train.trajectories.set_index(["demo_id", "step"])
    largest = 0.0
    for demo_id, source in zip(copies["demo_id"], copies["source_demo"], strict=True):
        pred = moved[moved["demo_id"] == demo_id].set_index("step")[XYZ].to_numpy()
        shift = pred - sources.loc[source][XYZ].to_numpy()  # (T, 3): the ridge's answer
        path = truth.loc[demo_id][XYZ].to_numpy() - recorded.loc[source][XYZ].to_numpy()
        np.testing.assert_allclose(path, shift, atol=1e-6)
        scene = out.scenes[out.scenes["demo_id"] == demo_id][XYZ].to_numpy()
        original = train.scenes[train.scenes["demo_id"] == source][XYZ].to_numpy()
        largest = max(largest, float(np.abs(scene - original).max()))
    assert largest > 0.05  # the scenes did move (normalised units)


def test_ridge_jitter_at_scale_zero_copies_the_recorded_demos() -> None:
    demos = aligned_demos(np.random.default_rng(4), {"a": 9})
    aug = AugmentParams(copies=2, angle_min_deg=0.0, angle_max_deg=1e-9)
    out = _val_sweep().ridge_jittered(demos, aug, "y", np.random.default_rng(0), 0.0)
    assert out.trajectories is not None
    copies = out.index[out.index["source"] == "augment"]
    for demo_id, source in zip(copies["demo_id"], copies["source_demo"], strict=True):
        a = out.trajectories[out.trajectories["demo_id"] == demo_id][XYZ].to_numpy()
        b = out.trajectories[out.trajectories["demo_id"] == source][XYZ].to_numpy()
        np.testing.assert_allclose(a, b, atol=1e-9)


def test_shifted_moves_each_copy_rigidly_and_horizontally_and_keeps_the_recorded_demos() -> None:
    demos = aligned_demos(np.random.default_rng(5), {"a": 9})
    aug = AugmentParams(copies=2, angle_min_deg=-30.0, angle_max_deg=30.0)
    rotated = augment_demos(demos, aug, "y", np.random.default_rng(0))
    out = _val_sweep().shifted(rotated, 30.0, "y", np.random.default_rng(1))
    assert out.trajectories is not None and rotated.trajectories is not None
    assert demos.stats is not None
    offsets = []
    for row in rotated.index.itertuples():
        table = []
        for a, b in ((out.scenes, rotated.scenes), (out.trajectories, rotated.trajectories)):
            moved = a[a["demo_id"] == row.demo_id][XYZ].to_numpy()
            table.append(moved - b[b["demo_id"] == row.demo_id][XYZ].to_numpy())
        delta = np.concatenate(table)  # (objects + steps, 3)
        np.testing.assert_allclose(delta, np.broadcast_to(delta[0], delta.shape), atol=1e-12)
        assert delta[0, 1] == 0.0  # nothing moves along the up axis
        if row.source == "augment":
            offsets.append(delta[0] * demos.stats.scale)
        else:
            assert not np.any(delta)
    spread = np.asarray(offsets)[:, [0, 2]]
    assert len(offsets) == 12 and np.all(np.abs(spread) > 0)
    assert 10.0 < float(np.sqrt(np.mean(spread**2))) < 60.0  # σ = 30 mm


def test_object_heading_frame_maps_each_rotated_copy_onto_its_demo_shifted() -> None:
    from tptraj.geometry import axis_vector, ndq, yaw_about

    demos = aligned_demos(np.random.default_rng(6), {"a": 6})
    aug = AugmentParams(copies=2, angle_min_deg=-45.0, angle_max_deg=45.0)
    rotated = augment_demos(demos, aug, "y", np.random.default_rng(0))
    anchor = str(rotated.scenes["individual"].iloc[0])  # an object every demo has
    out = _val_sweep().in_object_heading(rotated, anchor, "y")
    assert out.trajectories is not None and rotated.trajectories is not None
    at = out.scenes[out.scenes["individual"] == anchor]
    assert np.allclose(yaw_about(at[["qx", "qy", "qz", "qw"]].to_numpy(), axis_vector("y")), 0)
    pose = ["x", "y", "z", "qx", "qy", "qz", "qw"]
    by_demo = {
        k: g.sort_values("step")[pose].to_numpy() for k, g in out.trajectories.groupby("demo_id")
    }
    before = {
        k: g.sort_values("step")[pose].to_numpy()
        for k, g in rotated.trajectories.groupby("demo_id")
    }
    for row in rotated.index.itertuples():
        copy, demo = by_demo[str(row.demo_id)], by_demo[str(row.source_demo)]
        shift = copy[:, :3] - demo[:, :3]  # a copy = its demo moved: one offset for every step
        np.testing.assert_allclose(shift, np.broadcast_to(shift[0], shift.shape), atol=1e-9)
        assert np.max(ndq(copy[:, 3:], demo[:, 3:])) < 1e-9  # and not turned
        # rigid: the distances between steps are those of the world frame
        world = before[str(row.demo_id)][:, :3]
        np.testing.assert_allclose(
            np.linalg.norm(np.diff(copy[:, :3], axis=0), axis=1),
            np.linalg.norm(np.diff(world, axis=0), axis=1),
            atol=1e-9,
        )


def test_orientation_only_heading_frame_turns_the_gripper_quaternions_alone() -> None:
    from tptraj.geometry import ndq

    demos = aligned_demos(np.random.default_rng(6), {"a": 6})
    aug = AugmentParams(copies=2, angle_min_deg=-45.0, angle_max_deg=45.0)
    rotated = augment_demos(demos, aug, "y", np.random.default_rng(0))
    anchor = str(rotated.scenes["individual"].iloc[0])
    both = _val_sweep().in_object_heading(rotated, anchor, "y")
    out = _val_sweep().in_object_heading(rotated, anchor, "y", orientation_only=True)
    assert out.trajectories is not None and both.trajectories is not None
    assert rotated.trajectories is not None
    assert out.scenes.equals(rotated.scenes)  # the tokens stay in the world frame
    key = ["demo_id", "step"]
    o, b, r = (
        t.sort_values(key) for t in (out.trajectories, both.trajectories, rotated.trajectories)
    )
    assert np.array_equal(o[XYZ].to_numpy(), r[XYZ].to_numpy())  # and so do the positions
    quat = ["qx", "qy", "qz", "qw"]
    # the gripper's quaternions are the whole frame's (where a copy's equal its demo's)
    assert np.max(ndq(o[quat].to_numpy(), b[quat].to_numpy())) < 1e-12
    assert np.max(ndq(o[quat].to_numpy(), r[quat].to_numpy())) > 1e-3


@pytest.mark.parametrize(("flag", "value"), [("--threads", "0"), ("--members", "0")])
def test_counts_below_one_are_refused_with_the_flag_named(flag: str, value: str) -> None:
    # before: --threads 0 fell back to train.threads without a word
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "probe", "9871", flag, value, "--log", "/dev/null"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 2
    assert f"{flag}: expected an integer >= 1, got 0" in done.stderr


def test_warped_copies_keep_their_path_ends_and_order_and_the_recorded_demos_stay(
    tmp_path: Path,
) -> None:
    demos = aligned_demos(np.random.default_rng(5), {"a": 6})
    out = augment_demos(demos, AugmentParams(copies=2), "y", np.random.default_rng(0))
    warped = _val_sweep().warped(out, 3.0, np.random.default_rng(1))
    # read back from Parquet, the poses come as a read-only view (pandas' copy-on-write), which
    # warped wrote into before it copied them
    out.write(tmp_path)
    read_back = _val_sweep().warped(DemoSet.read(tmp_path), 3.0, np.random.default_rng(1))
    assert read_back.trajectories is not None and warped.trajectories is not None
    np.testing.assert_array_equal(
        read_back.trajectories[["x", "y", "z"]], warped.trajectories[["x", "y", "z"]]
    )
    assert out.trajectories is not None and warped.trajectories is not None
    before = out.trajectories.set_index(["demo_id", "step"]).sort_index()
    after = warped.trajectories.set_index(["demo_id", "step"]).sort_index()
    assert before.index.equals(after.index)
    source = dict(zip(out.index["demo_id"], out.index["source"], strict=True))
    for demo_id in out.demo_ids:
        new = after[after.index.get_level_values("demo_id") == demo_id]
        old = before[before.index.get_level_values("demo_id") == demo_id]
        if source[demo_id] != "augment":
            pd.testing.assert_frame_equal(new, old)  # recorded demos are left alone
            continue
        moved = np.linalg.norm(new[XYZ].to_numpy() - old[XYZ].to_numpy(), axis=1)
        assert moved[0] < 1e-12 and moved[-1] < 1e-12 and moved.max() > 1e-3  # ends kept
        # every new point lies on the old path's polyline, visited in order: re-timed only
        old_xyz, new_xyz = old[XYZ].to_numpy(), new[XYZ].to_numpy()
        seg = np.diff(old_xyz, axis=0)
        progress = []
        for p in new_xyz:
            t = np.clip(np.einsum("ij,ij->i", p - old_xyz[:-1], seg) / (seg**2).sum(1), 0, 1)
            dist = np.linalg.norm(old_xyz[:-1] + t[:, None] * seg - p, axis=1)
            k = int(np.argmin(dist))
            assert dist[k] < 1e-9
            progress.append(k + t[k])
        assert np.all(np.diff(progress) >= -1e-9)
        q = new[["qx", "qy", "qz", "qw"]].to_numpy()
        assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
    pd.testing.assert_frame_equal(warped.scenes, out.scenes)


def test_mixed_demos_interpolate_two_recorded_demos_of_one_task() -> None:
    demos = aligned_demos(np.random.default_rng(6), {"a": 6, "b": 6})
    out = augment_demos(demos, AugmentParams(copies=1), "y", np.random.default_rng(0))
    mixed = _val_sweep().mixed(out, 4, 0.5, np.random.default_rng(2))
    assert mixed.trajectories is not None and out.trajectories is not None
    new = mixed.index.iloc[len(out.index) :]
    assert len(new) == 8 and (new.groupby("task").size() == 4).all()
    assert (new["source_demo"] == new["demo_id"]).all()  # a recorded demo for the hull
    pd.testing.assert_frame_equal(mixed.index.iloc[: len(out.index)], out.index)
    recorded = out.index[out.index["source_demo"] == out.index["demo_id"]]
    trajs = {k: v.sort_values("step") for k, v in out.trajectories.groupby("demo_id")}
    task_of = dict(zip(recorded["demo_id"], recorded["task"], strict=True))
    for name, task in zip(new["demo_id"], new["task"], strict=True):
        path = mixed.trajectories[mixed.trajectories["demo_id"] == name].sort_values("step")
        xyz = path[XYZ].to_numpy()
        # some pair i ≠ j of the task's recorded demos and one α ≥ 0.5 give every step
        first = name.split("~mix")[0]
        assert task_of[first] == task
        fits = []
        for other in (d for d, t in task_of.items() if t == task and d != first):
            a, b = trajs[first][XYZ].to_numpy(), trajs[other][XYZ].to_numpy()
            alpha = float(np.sum((xyz - b) * (a - b)) / np.sum((a - b) ** 2))
            fits.append((np.abs(alpha * a + (1 - alpha) * b - xyz).max(), alpha))
        err, alpha = min(fits)
        assert err < 1e-12 and 0.5 <= alpha <= 1.0
        q = path[["qx", "qy", "qz", "qw"]].to_numpy()
        assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
        assert set(mixed.scenes.loc[mixed.scenes["demo_id"] == name, "individual"]) == set(
            out.scenes.loc[out.scenes["demo_id"] == first, "individual"]
        )


def test_position_only_entries_hide_a_type_everywhere_or_in_one_task() -> None:
    demos = aligned_demos(np.random.default_rng(7), {"a": 6, "b": 6})
    sweep = _val_sweep()
    types = sorted(demos.scenes["object_type"].unique())
    task = dict(zip(demos.index["demo_id"], demos.index["task"], strict=True))
    hide = types[0]
    for entries, hidden_in in (([hide], {"a", "b"}), ([f"b/{hide}"], {"b"}), ([], set())):
        out = sweep.without_orientation(demos, entries)
        tasks = out.scenes["demo_id"].map(task)
        hidden = (out.scenes["object_type"] == hide) & tasks.isin(hidden_in)
        assert not out.scenes.loc[hidden, "has_orientation"].any()
        assert (out.scenes.loc[hidden, ["qx", "qy", "qz", "qw"]].to_numpy() == [0, 0, 0, 1]).all()
        kept = out.scenes[~hidden.to_numpy()]
        pd.testing.assert_frame_equal(kept, demos.scenes[~hidden.to_numpy()])
