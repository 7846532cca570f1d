"""DemoSet: the in-memory form of the (index, scenes, trajectories) artifacts.

A DemoSet knows its units: `stats is None` means world mm, otherwise positions are normalised
by `stats`. A set without trajectories is a prediction request (scenes + the number of steps
to predict per demo, `index.n_steps`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from schemas.demos import IndexRow, SceneRow, TrajectoryRow
from schemas.prep_reports import StatsFile
from tptraj import io
from tptraj.prep.normalise import NormStats

POSE = ["x", "y", "z", "qx", "qy", "qz", "qw"]


def read_stats(path: str | Path) -> NormStats:
    """A `stats.json` (the normalise stage's, or a saved model's copy), validated as StatsFile."""
    return NormStats.from_record(io.read_record(path, StatsFile))


@dataclass(frozen=True)
class DemoSet:
    index: pd.DataFrame  # IndexRow table
    scenes: pd.DataFrame  # SceneRow table
    trajectories: pd.DataFrame | None = None  # TrajectoryRow table, or None for a request
    stats: NormStats | None = None  # None: world mm

    def __post_init__(self) -> None:
        ids = set(self.index["demo_id"])
        missing = ids - set(self.scenes["demo_id"])
        if missing:
            raise ValueError(f"DemoSet: demo {sorted(missing)[0]!r} has no scene rows")
        for name, table in (("scenes", self.scenes), ("trajectories", self.trajectories)):
            orphans = set() if table is None else set(table["demo_id"]) - ids
            if orphans:
                raise ValueError(
                    f"DemoSet: {name} hold rows of {len(orphans)} demo(s) that the index does "
                    f"not list, e.g. {sorted(orphans)[0]!r} (expected every demo in the index)"
                )
        if self.trajectories is not None:
            lengths = self.trajectories.groupby("demo_id", sort=False).size()
            expected = self.index.set_index("demo_id")["n_steps"]
            for demo in self.index["demo_id"]:
                got = int(lengths.get(demo, 0))
                if got != int(expected[demo]):
                    raise ValueError(
                        f"DemoSet: demo {demo!r}: index.n_steps = "
                        f"{int(expected[demo])}, trajectories have {got} rows"
                    )

    # --- construction / persistence ------------------------------------------------------

    @classmethod
    def read(
        cls, directory: str | Path, stats: NormStats | None = None, with_trajectories: bool = True
    ) -> DemoSet:
        d = Path(directory)
        trajectories = (
            io.read_table(d / "trajectories.parquet", TrajectoryRow) if with_trajectories else None
        )
        index = io.read_table(d / "index.parquet", IndexRow)
        scenes = io.read_table(d / "scenes.parquet", SceneRow)
        try:
            return cls(index=index, scenes=scenes, trajectories=trajectories, stats=stats)
        except ValueError as err:
            raise ValueError(f"{d}: {err}") from err

    def write(self, directory: str | Path) -> None:
        d = Path(directory)
        io.write_table(self.index, IndexRow, d / "index.parquet")
        io.write_table(self.scenes, SceneRow, d / "scenes.parquet")
        if self.trajectories is not None:
            io.write_table(self.trajectories, TrajectoryRow, d / "trajectories.parquet")

    # --- selection -----------------------------------------------------------------------

    def select(self, demo_ids: list[str] | np.ndarray | pd.Series) -> DemoSet:
        keep = set(demo_ids)
        traj = None
        if self.trajectories is not None:
            traj = self.trajectories[self.trajectories["demo_id"].isin(keep)].reset_index(drop=True)
        return replace(
            self,
            index=self.index[self.index["demo_id"].isin(keep)].reset_index(drop=True),
            scenes=self.scenes[self.scenes["demo_id"].isin(keep)].reset_index(drop=True),
            trajectories=traj,
        )

    def split(self, name: str) -> DemoSet:
        return self.select(self.index.loc[self.index["split"] == name, "demo_id"])

    def task(self, name: str) -> DemoSet:
        return self.select(self.index.loc[self.index["task"] == name, "demo_id"])

    def without_trajectories(self) -> DemoSet:
        return replace(self, trajectories=None)

    @property
    def demo_ids(self) -> list[str]:
        return list(self.index["demo_id"])

    @property
    def is_recorded(self) -> NDArray[np.bool_]:
        """(N,) per index row: a recorded demo (index.source_demo == demo_id), not an augmented
        copy of one."""
        return (self.index["demo_id"] == self.index["source_demo"]).to_numpy(bool)

    @property
    def recorded_ids(self) -> list[str]:
        """The recorded demos' ids, in index order."""
        return list(self.index.loc[self.is_recorded, "demo_id"])

    @property
    def tasks(self) -> list[str]:
        return sorted(self.index["task"].unique())

    def __len__(self) -> int:
        return len(self.index)

    # --- units ---------------------------------------------------------------------------

    def to_world(self) -> DemoSet:
        if self.stats is None:
            return self
        return replace(
            self,
            scenes=self.stats.inverse(self.scenes),
            trajectories=None
            if self.trajectories is None
            else self.stats.inverse(self.trajectories),
            stats=None,
        )

    def to_normalised(self, stats: NormStats) -> DemoSet:
        world = self.to_world()
        return replace(
            world,
            scenes=stats.forward(world.scenes),
            trajectories=None if world.trajectories is None else stats.forward(world.trajectories),
            stats=stats,
        )

    # --- arrays --------------------------------------------------------------------------

    def trajectory_array(self, demo_ids: list[str] | None = None) -> np.ndarray:
        """Poses (N, T, 7) [x, y, z, qx, qy, qz, qw] of demos that share one length T."""
        if self.trajectories is None:
            raise ValueError("DemoSet.trajectory_array: this set has no trajectories")
        ids = self.demo_ids if demo_ids is None else demo_ids
        groups = dict(tuple(self.trajectories.groupby("demo_id", sort=False)))
        arrays = [groups[d].sort_values("step")[POSE].to_numpy(np.float64) for d in ids]
        lengths = {len(a) for a in arrays}
        if len(lengths) > 1:
            raise ValueError(f"DemoSet.trajectory_array: demos have different lengths {lengths}")
        return np.stack(arrays) if arrays else np.zeros((0, 0, 7))

    def has_orientation(self, demo_id: str) -> bool:
        row = self.index.loc[self.index["demo_id"] == demo_id, "has_orientation"]
        return bool(row.iloc[0])


def trajectories_frame(demo_ids: list[str], poses: np.ndarray, rate_hz: float) -> pd.DataFrame:
    """A TrajectoryRow table from poses (N, T, 7); t = step / rate_hz."""
    n, steps, _ = poses.shape
    df = pd.DataFrame(poses.reshape(n * steps, 7), columns=POSE)
    df.insert(0, "t", np.tile(np.arange(steps) / rate_hz, n))
    df.insert(0, "step", np.tile(np.arange(steps, dtype=np.int64), n))
    df.insert(0, "demo_id", np.repeat(np.asarray(demo_ids, dtype=object), steps))
    return df
