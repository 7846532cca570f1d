"""Isotropic z-score normalisation of positions (thesis §3.3.4).

One mean vector and one scale for x, y and z together (so distances keep their proportions),
fitted on the train split only; quaternions are untouched. The inverse is exact.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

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
        return {"mean": list(self.mean), "scale": self.scale, "units": "mm",
                "rule": "isotropic z-score: (p - mean) / scale"}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> NormStats:
        mean = data["mean"]
        if len(mean) != 3:
            raise ValueError(f"stats.mean: expected 3 values, got {len(mean)}")
        return cls(mean=(float(mean[0]), float(mean[1]), float(mean[2])),
                   scale=float(data["scale"]))

    def forward(self, df: pd.DataFrame) -> pd.DataFrame:
        """Normalise the x, y, z columns of a scenes or trajectories table (copy)."""
        out = df.copy()
        out[POSITION] = (df[POSITION].to_numpy(np.float64) - np.asarray(self.mean)) / self.scale
        return out

    def inverse(self, df: pd.DataFrame) -> pd.DataFrame:
        """World mm from normalised x, y, z (copy)."""
        out = df.copy()
        out[POSITION] = df[POSITION].to_numpy(np.float64) * self.scale + np.asarray(self.mean)
        return out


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
