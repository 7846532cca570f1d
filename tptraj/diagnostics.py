"""Error analyses beyond the protocol's scores, for benchmark scripts (no stage uses them, so
changing them reruns nothing in the DAGs)."""

from __future__ import annotations

import numpy as np

from tptraj.geometry import FloatArray


def timing_and_path(
    pred: FloatArray, truth: FloatArray, moving_mm: float = 1.0
) -> dict[str, float]:
    """Where a position error comes from: timing or path. pred, truth: (T, 3) in mm.

    - ade_mm: the ADE;
    - path_mm: mean distance from each predicted point to the nearest point of the true path
      at any step: how far the predicted path is from the true one, its timing forgiven;
    - along_mm / cross_mm: mean of the error's component along and across the true direction
      of motion, over the steps where the truth moves more than `moving_mm` per step
      (central differences); NaN when it never does.
    """
    pred, truth = np.asarray(pred, np.float64), np.asarray(truth, np.float64)
    if pred.shape != truth.shape or pred.ndim != 2 or pred.shape[1] != 3 or len(pred) < 2:
        raise ValueError(
            f"timing_and_path: expected two (T ≥ 2, 3) arrays, got {pred.shape} and {truth.shape}"
        )
    err = pred - truth  # (T, 3)
    nearest = np.linalg.norm(pred[:, None] - truth[None], axis=2).min(axis=1)  # (T,)
    velocity = np.gradient(truth, axis=0)  # (T, 3), mm per step
    speed = np.linalg.norm(velocity, axis=1)
    moving = speed > moving_mm
    direction = velocity[moving] / speed[moving, None]
    along = np.sum(err[moving] * direction, axis=1)
    cross = np.linalg.norm(err[moving] - along[:, None] * direction, axis=1)
    return {
        "ade_mm": float(np.linalg.norm(err, axis=1).mean()),
        "path_mm": float(nearest.mean()),
        "along_mm": float(np.abs(along).mean()) if moving.any() else float("nan"),
        "cross_mm": float(cross.mean()) if moving.any() else float("nan"),
    }
