"""Scores of predicted trajectories against ground truth (design.md §6), and the evaluation loop.

- ADE (mm): mean over steps of ‖p̂ − p‖ per test demo; start and end errors (first/last step).
- NDQ: mean over steps of min(‖q̂ − q‖, ‖q̂ + q‖) (`tptraj.geometry.ndq`), only for demos whose
  gripper orientation is known (`index.has_orientation`); `None` (n/a) otherwise, never 0.
Summaries per model and task: mean ± std over demos (std with ddof = 0; 0 for one demo).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np
import pandas as pd

from tptraj.data import POSE, DemoSet
from tptraj.geometry import FloatArray, ndq

QUAT = ["qx", "qy", "qz", "qw"]
XYZ = ["x", "y", "z"]


def ade(pred: FloatArray, truth: FloatArray) -> float:
    """Average displacement error: mean ‖pred − truth‖ over steps. pred, truth: (T, 3)."""
    pred, truth = np.asarray(pred, np.float64), np.asarray(truth, np.float64)
    if pred.shape != truth.shape or pred.ndim != 2 or pred.shape[1] != 3:
        raise ValueError(f"ade: expected two (T, 3) arrays, got {pred.shape} and {truth.shape}")
    return float(np.mean(np.linalg.norm(pred - truth, axis=1)))


def trajectory_metrics(
    pred: FloatArray, truth: FloatArray, has_orientation: bool
) -> dict[str, float | None]:
    """ade_mm, start_mm, end_mm, ndq of one demo. pred, truth: (T, 7) poses in world mm."""
    if pred.shape != truth.shape or pred.shape[-1] != 7 or len(pred) == 0:
        raise ValueError(
            f"trajectory_metrics: expected two (T, 7) arrays, got {pred.shape} and {truth.shape}"
        )
    err = np.linalg.norm(pred[:, :3] - truth[:, :3], axis=1)
    return {
        "ade_mm": float(err.mean()),
        "start_mm": float(err[0]),
        "end_mm": float(err[-1]),
        "ndq": float(np.mean(ndq(pred[:, 3:], truth[:, 3:]))) if has_orientation else None,
    }


def _poses_by_demo(df: pd.DataFrame) -> dict[str, FloatArray]:
    return {
        str(d): g.sort_values("step")[POSE].to_numpy(np.float64)
        for d, g in df.groupby("demo_id", sort=False)
    }


def score_demos(predictions: pd.DataFrame, truth: DemoSet) -> pd.DataFrame:
    """Per-demo metrics of one model's predictions (TrajectoryRow table, world mm) against
    `truth` (world DemoSet with trajectories). Columns: demo_id, task, ade_mm, start_mm,
    end_mm, ndq (NaN where n/a)."""
    if truth.stats is not None or truth.trajectories is None:
        raise ValueError("score_demos: truth must be a world-unit DemoSet with trajectories")
    pred = _poses_by_demo(predictions)
    true = _poses_by_demo(truth.trajectories)
    rows = []
    for demo, task, has_ori in truth.index[["demo_id", "task", "has_orientation"]].itertuples(
        index=False
    ):
        if demo not in pred:
            raise ValueError(f"predictions: no rows for test demo {demo!r}")
        if pred[demo].shape != true[demo].shape:
            raise ValueError(
                f"predictions: demo {demo!r} has {len(pred[demo])} steps, the "
                f"ground truth {len(true[demo])}"
            )
        m = trajectory_metrics(pred[demo], true[demo], bool(has_ori))
        rows.append(
            {
                "demo_id": demo,
                "task": task,
                **{k: (np.nan if v is None else v) for k, v in m.items()},
            }
        )
    return pd.DataFrame(rows)


def _summary(df: pd.DataFrame) -> dict[str, Any]:
    ndq_values = df["ndq"].dropna()
    return {
        "n_demos": len(df),
        "ade_mm": float(df["ade_mm"].mean()),
        "ade_mm_std": float(df["ade_mm"].std(ddof=0)),
        "start_mm": float(df["start_mm"].mean()),
        "end_mm": float(df["end_mm"].mean()),
        "ndq": float(ndq_values.mean()) if len(ndq_values) else None,
    }


def summarise(per_demo: pd.DataFrame) -> dict[str, Any]:
    """{"all": summary, "tasks": {task: summary}} of a score_demos table."""
    return {
        "all": _summary(per_demo),
        "tasks": {str(t): _summary(g) for t, g in per_demo.groupby("task", sort=True)},
    }


class Predictor(Protocol):
    def predict(self, scenes: DemoSet) -> pd.DataFrame: ...


def evaluate_models(
    models: Mapping[str, Predictor],
    request: DemoSet,
    truth: DemoSet,
    fit_seconds: dict[str, dict[str, Any]],
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Every model predicts every scene of `request` (any units); scored in world mm.

    truth: world DemoSet of the same demos; fit_seconds: per model {"total": s | None,
    "tasks": {task: s}}. Returns (predictions with a `model` column, metrics).
    """
    world_request = request.to_world().without_trajectories()
    frames, metrics = [], {}
    for name, model in models.items():
        start = time.perf_counter()
        pred = model.predict(world_request)
        infer_s = time.perf_counter() - start
        per_demo = score_demos(pred, truth)
        summary = summarise(per_demo)
        summary["fit_s"] = fit_seconds.get(name, {}).get("total")
        summary["infer_ms_per_traj"] = 1000.0 * infer_s / max(len(request), 1)
        for task, s in summary["tasks"].items():
            s["fit_s"] = fit_seconds.get(name, {}).get("tasks", {}).get(task)
        metrics[name] = summary
        frames.append(pred.assign(model=name))
    predictions = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
    return predictions, {"models": metrics}


def ade_table(metrics: dict[str, Any]) -> pd.DataFrame:
    """Long table label, model, task, ade_mm, ade_mm_std (task "all" = every test demo;
    label = "model | task", one bar per row in `dvc plots`)."""
    rows = []
    for name, m in metrics["models"].items():
        for task, s in [("all", m["all"]), *m["tasks"].items()]:
            rows.append(
                {
                    "label": f"{name} | {task}",
                    "model": name,
                    "task": task,
                    "ade_mm": s["ade_mm"],
                    "ade_mm_std": s["ade_mm_std"],
                }
            )
    return pd.DataFrame(rows, columns=["label", "model", "task", "ade_mm", "ade_mm_std"])


def scoreboard(metrics: dict[str, Any]) -> str:
    """Plain-text table model × task: ADE mm ± std / NDQ, plus fit s and inference ms."""
    models = metrics["models"]
    tasks = sorted({t for m in models.values() for t in m["tasks"]})
    head = ["model", *tasks, "all", "fit s", "infer ms"]
    lines = []
    for name, m in models.items():
        cells = [name]
        for s in [*(m["tasks"].get(t) for t in tasks), m["all"]]:
            if s is None:
                cells.append("–")
                continue
            q = "n/a" if s["ndq"] is None else f"{s['ndq']:.3f}"
            cells.append(f"{s['ade_mm']:.1f}±{s['ade_mm_std']:.1f} / {q}")
        cells.append("–" if m["fit_s"] is None else f"{m['fit_s']:.2f}")
        cells.append(f"{m['infer_ms_per_traj']:.2f}")
        lines.append(cells)
    widths = [max(len(str(r[i])) for r in [head, *lines]) for i in range(len(head))]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    out = [fmt.format(*head), fmt.format(*("-" * w for w in widths))]
    out += [fmt.format(*r) for r in lines]
    return "ADE mm ± std / NDQ per task (test split)\n" + "\n".join(out)
