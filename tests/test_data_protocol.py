"""DemoSet units, NormStats and the estimator protocol's base-class behaviour."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from schemas.demos import IndexRow
from schemas.params.base import ParamsSection
from tptraj import io
from tptraj.data import DemoSet, trajectories_frame
from tptraj.models.protocol import NotFittedError, TrajectoryModel, load_arrays, save_arrays
from tptraj.prep.normalise import NormStats, fit_stats


def tiny_set(rng: np.random.Generator, n: int = 3, steps: int = 5) -> DemoSet:
    ids = [f"d{i}" for i in range(n)]
    poses = np.zeros((n, steps, 7))
    poses[..., :3] = rng.normal(size=(n, steps, 3)) * 100 + [-1700, -300, -1600]
    poses[..., 6] = 1.0
    index = pd.DataFrame(
        {
            "demo_id": ids,
            "task": "pour",
            "n_steps": steps,
            "split": "train",
            "source": "test",
            "source_demo": ids,
            "has_orientation": True,
        }
    )
    scenes = pd.DataFrame(
        {
            "demo_id": ids,
            "individual": "cup1",
            "object_type": "cup",
            "x": poses[:, -1, 0],
            "y": poses[:, -1, 1],
            "z": poses[:, -1, 2],
            "qx": 0.0,
            "qy": 0.0,
            "qz": 0.0,
            "qw": 1.0,
            "has_orientation": True,
            "fit_rms_mm": 0.0,
            "n_markers": 4,
            "n_frames": 1,
        }
    )
    return DemoSet(index=index, scenes=scenes, trajectories=trajectories_frame(ids, poses, 12.5))


def traj(data: DemoSet) -> pd.DataFrame:
    assert data.trajectories is not None
    return data.trajectories


class GoalOffset(TrajectoryModel):
    """Test double: predicts the mean offset of the trajectory from the first object."""

    name = "goal_offset"
    config_class = ParamsSection

    def _fit(self, train, val, rng):
        traj = train.trajectory_array()
        goal = train.scenes[["x", "y", "z"]].to_numpy()
        self.offset_ = (traj[..., :3] - goal[:, None, :]).mean(axis=0)

    def _predict(self, request):
        goal = request.scenes[["x", "y", "z"]].to_numpy()
        poses = np.zeros((len(goal), len(self.offset_), 7))
        poses[..., :3] = goal[:, None, :] + self.offset_
        poses[..., 6] = 1.0
        return trajectories_frame(request.demo_ids, poses, 12.5)

    def _save_state(self, directory: Path) -> None:
        save_arrays(directory / "state.npz", {"offset": self.offset_})

    def _load_state(self, directory: Path) -> None:
        self.offset_ = load_arrays(directory / "state.npz")["offset"]


def test_norm_stats_exact_inverse(rng: np.random.Generator) -> None:
    data = tiny_set(rng)
    stats = fit_stats(traj(data))
    back = stats.inverse(stats.forward(traj(data)))
    assert (
        np.max(np.abs(back[["x", "y", "z"]].to_numpy() - traj(data)[["x", "y", "z"]].to_numpy()))
        < 1e-9
    )
    assert NormStats.from_json(stats.to_json()) == stats
    normed = stats.forward(traj(data))[["x", "y", "z"]].to_numpy()
    assert np.allclose(normed.mean(axis=0), 0, atol=1e-12)
    assert np.isclose(np.mean(np.sum(normed**2, axis=1)), 3.0)  # one scale for all axes


def test_demoset_units_round_trip(rng: np.random.Generator) -> None:
    data = tiny_set(rng)
    stats = fit_stats(traj(data))
    normed = data.to_normalised(stats)
    assert normed.stats == stats
    world = normed.to_world()
    assert np.allclose(world.scenes["x"], data.scenes["x"])


def test_demoset_rejects_length_mismatch(rng: np.random.Generator) -> None:
    data = tiny_set(rng)
    with pytest.raises(ValueError, match=r"index\.n_steps = 6, trajectories have 5 rows"):
        DemoSet(
            index=data.index.assign(n_steps=6), scenes=data.scenes, trajectories=data.trajectories
        )


def test_demoset_rejects_rows_of_demos_the_index_does_not_list(
    rng: np.random.Generator, tmp_path: Path
) -> None:
    data = tiny_set(rng)
    first = data.demo_ids[0]
    index = data.index[data.index["demo_id"] != first]
    scenes = data.scenes[data.scenes["demo_id"] != first]
    with pytest.raises(ValueError, match=rf"trajectories hold rows of 1 demo.*{first!r}"):
        DemoSet(index=index, scenes=scenes, trajectories=data.trajectories)
    with pytest.raises(ValueError, match=rf"scenes hold rows of 1 demo.*{first!r}"):
        DemoSet(index=index, scenes=data.scenes)
    # a set read from files names the folder; the tables were each valid on their own
    data.write(tmp_path)
    io.write_table(index, IndexRow, tmp_path / "index.parquet")
    with pytest.raises(ValueError, match=re.escape(str(tmp_path)) + ": DemoSet: scenes hold"):
        DemoSet.read(tmp_path)


def test_protocol_units_and_persistence(tmp_path: Path, rng: np.random.Generator) -> None:
    data = tiny_set(rng)
    stats = fit_stats(traj(data))
    model = GoalOffset()
    with pytest.raises(NotFittedError):
        model.predict(data)
    with pytest.raises(ValueError, match="expected a normalised training set"):
        model.fit(data, None, rng)
    model.fit(data.to_normalised(stats), None, rng)
    world_pred = model.predict(data)  # world in -> world out
    truth = data.trajectory_array()
    expected = data.scenes[["x", "y", "z"]].to_numpy()[:, None, :] + (
        truth[..., :3] - data.scenes[["x", "y", "z"]].to_numpy()[:, None, :]
    ).mean(axis=0)
    assert np.allclose(world_pred[["x", "y", "z"]].to_numpy().reshape(3, 5, 3), expected)
    norm_pred = model.predict(data.to_normalised(stats))  # normalised in -> normalised out
    assert np.allclose(stats.inverse(norm_pred)[["x", "y", "z"]], world_pred[["x", "y", "z"]])
    model.save(tmp_path / "m")
    loaded = GoalOffset.load(tmp_path / "m")
    pd.testing.assert_frame_equal(loaded.predict(data), world_pred)


def test_save_arrays_refuses_objects(tmp_path: Path) -> None:
    with pytest.raises(TypeError, match="object array"):
        save_arrays(tmp_path / "x.npz", {"a": np.array([{}], dtype=object)})
