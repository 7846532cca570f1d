"""normalise: exact inverse, stats from the train split only, quaternions untouched."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tptraj.data import DemoSet
from tptraj.prep.normalise import NormStats, normalise_demos

from .test_prep_synth import make_demos


def split_demos(rng: np.random.Generator) -> DemoSet:
    demos, _ = make_demos(rng, {"a": 8, "b": 6})
    split = np.where(
        np.arange(len(demos)) % 4 == 0,
        "test",
        np.where(np.arange(len(demos)) % 4 == 1, "val", "train"),
    )
    return replace(demos, index=demos.index.assign(split=split))


def test_inverse_is_exact_and_quaternions_untouched(rng: np.random.Generator) -> None:
    demos = split_demos(rng)
    for fit_on in ("trajectories", "trajectories+scenes"):
        out, stats = normalise_demos(demos, fit_on)
        assert out.stats == stats and out.trajectories is not None
        assert demos.trajectories is not None
        back = out.to_world()
        assert back.trajectories is not None
        cols = ["x", "y", "z"]
        np.testing.assert_allclose(
            back.trajectories[cols], demos.trajectories[cols], rtol=0, atol=1e-9
        )
        np.testing.assert_allclose(back.scenes[cols], demos.scenes[cols], rtol=0, atol=1e-9)
        q = ["qx", "qy", "qz", "qw"]
        np.testing.assert_array_equal(out.trajectories[q], demos.trajectories[q])
        np.testing.assert_array_equal(out.scenes[q], demos.scenes[q])
        # the round trip through stats.json is exact too
        assert NormStats.from_json(stats.to_json()) == stats


def test_train_positions_are_z_scored_isotropically(rng: np.random.Generator) -> None:
    demos = split_demos(rng)
    out, stats = normalise_demos(demos)
    assert out.trajectories is not None and demos.trajectories is not None
    train = out.split("train").trajectories
    assert train is not None
    p = train[["x", "y", "z"]].to_numpy()
    np.testing.assert_allclose(p.mean(axis=0), 0.0, atol=1e-9)
    np.testing.assert_allclose(np.mean(np.sum(p**2, axis=1)) / 3, 1.0, rtol=1e-9)
    # one scale on every axis: distances shrink by exactly 1 / scale
    a = demos.trajectories[["x", "y", "z"]].to_numpy()
    b = out.trajectories[["x", "y", "z"]].to_numpy()
    np.testing.assert_allclose(
        np.linalg.norm(b[1:] - b[:-1], axis=1) * stats.scale,
        np.linalg.norm(a[1:] - a[:-1], axis=1),
        rtol=1e-9,
    )


def test_stats_depend_only_on_the_train_split(rng: np.random.Generator) -> None:
    demos = split_demos(rng)
    _, stats = normalise_demos(demos, "trajectories+scenes")
    assert demos.trajectories is not None
    held_out = demos.index.loc[demos.index["split"] != "train", "demo_id"]
    traj = demos.trajectories.copy()
    traj.loc[traj["demo_id"].isin(held_out), "x"] += 5000.0
    scenes = demos.scenes.copy()
    scenes.loc[scenes["demo_id"].isin(held_out), "z"] -= 3000.0
    _, stats_moved = normalise_demos(
        replace(demos, trajectories=traj, scenes=scenes), "trajectories+scenes"
    )
    assert stats_moved == stats
    train_id = demos.index.loc[demos.index["split"] == "train", "demo_id"].iloc[0]
    traj.loc[traj["demo_id"] == train_id, "x"] += 50.0
    _, stats_train_moved = normalise_demos(replace(demos, trajectories=traj), "trajectories+scenes")
    assert stats_train_moved != stats


def test_needs_a_train_split(rng: np.random.Generator) -> None:
    demos, _ = make_demos(rng, {"a": 3})
    with pytest.raises(ValueError, match="expected ≥ 1 train demo"):
        normalise_demos(demos)
    out, _ = normalise_demos(replace(demos, index=demos.index.assign(split="train")))
    with pytest.raises(ValueError, match="already normalised"):
        normalise_demos(out)
