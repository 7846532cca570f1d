"""Isotropic z-score normalisation of positions (thesis §3.3.4).

One mean vector and one scale for x, y and z together (so distances keep their proportions),
fitted on the train split only; quaternions are untouched. The inverse is exact up to
floating-point rounding (≈ 1e-13 mm at the lab's −2000 mm offsets).

Because the scale is the same on every axis, the map is a similarity (translation + uniform
scale): rigid motions stay rigid motions in normalised space, which is why `augment` can
rotate normalised scenes about the vertical axis.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from schemas.prep_reports import StatsFile

if TYPE_CHECKING:  # tptraj.data imports this module for NormStats
    from tptraj.data import DemoSet

POSITION = ["x", "y", "z"]


@dataclass(frozen=True)
class NormStats:
    """x_normalised = (x_world − mean) / scale, the same scale on every axis."""

    mean: tuple[float, float, float]
    scale: float

    def __post_init__(self) -> None:
        if not (np.all(np.isfinite(self.mean)) and np.isfinite(self.scale) and self.scale > 0):
            raise ValueError(f"NormStats: expected finite mean and scale > 0, got {self}")

    def to_json(self) -> dict[str, Any]:
        return {
            "mean": list(self.mean),
            "scale": self.scale,
            "units": "mm",
            "rule": "isotropic z-score: (p - mean) / scale",
        }

    @classmethod
    def from_record(cls, record: StatsFile) -> NormStats:
        """From stats.json as read by `tptraj.io.read_record(path, StatsFile)`."""
        return cls(mean=(record.mean[0], record.mean[1], record.mean[2]), scale=record.scale)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> NormStats:
        """From stats.json's content (a dict), validated as StatsFile."""
        return cls.from_record(StatsFile.model_validate(data))

    def forward(self, df: pd.DataFrame) -> pd.DataFrame:
        """Normalise the x, y, z columns of a scenes or trajectories table (copy)."""
        out = df.copy()
        out[POSITION] = self.forward_positions(df[POSITION].to_numpy(np.float64))
        return out

    def inverse(self, df: pd.DataFrame) -> pd.DataFrame:
        """World mm from normalised x, y, z (copy)."""
        out = df.copy()
        out[POSITION] = self.inverse_positions(df[POSITION].to_numpy(np.float64))
        return out

    def forward_positions(self, p: np.ndarray) -> np.ndarray:
        """Normalised positions from world mm. p: (..., 3)."""
        return (p - np.asarray(self.mean)) / self.scale

    def inverse_positions(self, p: np.ndarray) -> np.ndarray:
        """World mm from normalised positions. p: (..., 3)."""
        return p * self.scale + np.asarray(self.mean)


def fit_stats(trajectories: pd.DataFrame) -> NormStats:
    """Mean vector and one isotropic scale of the given (train) trajectory positions.

    The scale is the root-mean-square distance to the mean divided by √3, i.e. the standard
    deviation pooled over the three axes.
    """
    p = trajectories[POSITION].to_numpy(np.float64)
    if len(p) < 2:
        raise ValueError(f"fit_stats: need ≥ 2 trajectory rows, got {len(p)}")
    mean = p.mean(axis=0)
    scale = float(np.sqrt(np.mean(np.sum((p - mean) ** 2, axis=1)) / 3.0))
    return NormStats(mean=(float(mean[0]), float(mean[1]), float(mean[2])), scale=scale)


def fit_stats_points(points: np.ndarray) -> NormStats:
    """`fit_stats` on raw positions (N, 3): mean vector and pooled isotropic scale."""
    return fit_stats(
        pd.DataFrame(np.asarray(points, dtype=np.float64).reshape(-1, 3), columns=POSITION)
    )


def normalise_demos(demos: DemoSet, fit_on: str = "trajectories") -> tuple[DemoSet, NormStats]:
    """Fit NormStats on the train split of a world-mm DemoSet and apply them to every split.

    fit_on: "trajectories" (train gripper positions) or "trajectories+scenes" (train gripper
    and object positions pooled). Trajectories and scene positions of all splits are
    normalised; quaternions, index and the other columns are untouched.
    """
    if demos.stats is not None:
        raise ValueError("normalise_demos: the input is already normalised (DemoSet.stats set)")
    train = demos.split("train")
    if train.trajectories is None or len(train) == 0:
        raise ValueError(
            "normalise_demos: expected ≥ 1 train demo with trajectories, got "
            f"{len(train)} (splits: {sorted(demos.index['split'].unique())})"
        )
    if fit_on == "trajectories":
        stats = fit_stats(train.trajectories)
    elif fit_on == "trajectories+scenes":
        stats = fit_stats_points(
            np.concatenate(
                [
                    train.trajectories[POSITION].to_numpy(np.float64),
                    train.scenes[POSITION].to_numpy(np.float64),
                ]
            )
        )
    else:
        raise ValueError(
            f"normalise_demos: fit_on must be 'trajectories' or "
            f"'trajectories+scenes', got {fit_on!r}"
        )
    return demos.to_normalised(stats), stats
