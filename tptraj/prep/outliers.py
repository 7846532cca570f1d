"""Invalid-demo filter and split assignment (thesis §3.3.1).

Rules, applied per task in this order (a demo dropped by one rule is not seen by the next):

1. sanity: fewer than `min_steps` steps → `too_short`; listed in the perception report's
   `flagged` entries (tracking failures, long tracker gaps, …) → `flagged_upstream` with the
   upstream reason.
2. iterated 3σ on the start and end points. Per pass, mean μ and spread of the kept demos'
   first and last positions. With `criterion: euclidean` (default) a demo is an outlier when
   ‖p − μ‖ / σ_r > `n_sigma` for its start or end point p, σ_r being the RMS distance to μ
   (σ_r² = σ_x² + σ_y² + σ_z²); with `per_axis` when |p_a − μ_a| / σ_a > `n_sigma` on any
   axis a (σ with ddof 0; every σ clamped below at `min_sigma_mm`). Euclidean is the
   default because per_axis makes six tests per demo: on the default synthetic lab (4 seeds)
   both found every injected fault, but per_axis also dropped up to 2 clean demos per task,
   euclidean none. All outliers of a pass go at once, μ and σ are recomputed from the rest,
   and passes repeat until one finds no new outlier — a gross outlier inflates σ enough to
   mask a milder one, which only a later pass exposes. A task with fewer than `min_demos`
   kept demos is not tested further.

   By default (`leave_one_out: true`) each demo is scored against μ and σ of the *other* kept
   demos. Scored against a set that includes itself, a single outlier among n demos can never
   exceed √(n − 1) σ (ddof 0): with 10 demos per task 3σ is unreachable, however far off the
   demo is. `leave_one_out: false` is the thesis' literal rule (fine at 40 demos).

Splits: per task the kept demos are shuffled (one seeded generator, tasks in sorted order)
and cut in the proportions `split.train : split.val : split.test` (30:5:5 of 40 like the
thesis), rounding val and test to the nearest count, at least one each when the task keeps
≥ 3 demos, train getting the rest. An index that already carries splits (no `unassigned`)
is honoured as is; a mix of assigned and unassigned rows is an error.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from schemas.params.prep import FilterParams, SplitWeights
from tptraj.data import DemoSet

SPLITS = ("train", "val", "test")


@dataclass(frozen=True)
class Drop:
    demo_id: str
    task: str
    reason: str
    detail: str
    n_steps: int
    pass_no: int | None = None
    z_start: tuple[float, ...] | None = None
    z_end: tuple[float, ...] | None = None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "demo_id": self.demo_id,
            "task": self.task,
            "reason": self.reason,
            "detail": self.detail,
            "n_steps": self.n_steps,
        }
        if self.pass_no is not None:
            out["pass"] = self.pass_no
            out["z_start"] = list(self.z_start or ())
            out["z_end"] = list(self.z_end or ())
            out["max_abs_z"] = float(
                max(np.abs(self.z_start or (0.0,)).max(), np.abs(self.z_end or (0.0,)).max())
            )
        return out


def z_scores(
    points: np.ndarray, criterion: str, min_sigma: float, leave_one_out: bool = True
) -> np.ndarray:
    """Signed per-axis z-scores (N, 3) or Euclidean ones (N, 1) of points (N, 3), N ≥ 3.

    leave_one_out: each point is scored against the mean and σ (ddof 0) of the *other*
    points; otherwise against all points, itself included (the thesis' reading).
    """
    n = len(points)
    if leave_one_out:
        total = points.sum(axis=0)
        mu = (total - points) / (n - 1)  # (N, 3): mean of the others
        if criterion == "per_axis":
            sq = (points**2).sum(axis=0)
            var = (sq - points**2) / (n - 1) - mu**2
            sigma = np.maximum(np.sqrt(np.maximum(var, 0.0)), min_sigma)
            return (points - mu) / sigma
        # RMS distance of the others to their own mean: E‖x‖² − ‖μ‖² over the others
        sq_norm = np.sum(points**2, axis=1)
        ms = (sq_norm.sum() - sq_norm) / (n - 1) - np.sum(mu**2, axis=1)
        sigma_r = np.maximum(np.sqrt(np.maximum(ms, 0.0)), min_sigma)
        return (np.linalg.norm(points - mu, axis=1) / sigma_r)[:, None]
    mu_all = points.mean(axis=0)
    if criterion == "per_axis":
        return (points - mu_all) / np.maximum(points.std(axis=0), min_sigma)
    dist = np.linalg.norm(points - mu_all, axis=1)
    return (dist / max(float(np.sqrt(np.mean(dist**2))), min_sigma))[:, None]


def iterated_outliers(
    starts: np.ndarray, ends: np.ndarray, params: FilterParams
) -> list[tuple[int, int, np.ndarray, np.ndarray]]:
    """Indices of start/end outliers found by iterated n-σ passes.

    starts, ends: (N, 3). Returns (row, pass number from 1, z_start, z_end) per outlier, the
    z-scores being those of the pass that removed it.
    """
    kept = np.arange(len(starts))
    found: list[tuple[int, int, np.ndarray, np.ndarray]] = []
    pass_no = 0
    while len(kept) >= params.min_demos:
        pass_no += 1
        zs = z_scores(starts[kept], params.criterion, params.min_sigma_mm, params.leave_one_out)
        ze = z_scores(ends[kept], params.criterion, params.min_sigma_mm, params.leave_one_out)
        worst = np.maximum(np.abs(zs).max(axis=1), np.abs(ze).max(axis=1))
        out = worst > params.n_sigma
        if not out.any():
            break
        found.extend((int(kept[k]), pass_no, zs[k], ze[k]) for k in np.flatnonzero(out))
        kept = kept[~out]
    return found


def split_counts(n: int, weights: SplitWeights) -> dict[str, int]:
    """Train/val/test counts for a task keeping n demos (proportional, ≥ 1 val/test if n ≥ 3)."""
    total = weights.train + weights.val + weights.test
    counts = {}
    for name in ("val", "test"):
        w = getattr(weights, name)
        c = int(np.floor(n * w / total + 0.5))
        if n >= 3 and w > 0:
            c = max(c, 1)
        counts[name] = c
    counts["train"] = n - counts["val"] - counts["test"]
    if counts["train"] < 1 and n >= 1:
        raise ValueError(f"split: {n} demos leave no training demo with weights {weights}")
    return counts


def assign_splits(
    index: pd.DataFrame, weights: SplitWeights, rng: np.random.Generator
) -> pd.Series:
    """Split per demo (aligned with `index`), stratified per task, from `rng`."""
    split = pd.Series("unassigned", index=index.index, dtype=object)
    for task in sorted(index["task"].unique()):
        rows = index.index[index["task"] == task].to_numpy()
        rows = rows[np.argsort(index.loc[rows, "demo_id"].to_numpy(), kind="stable")]
        order = rows[rng.permutation(len(rows))]
        counts = split_counts(len(rows), weights)
        labels = np.repeat(
            np.asarray(SPLITS, dtype=object), [counts["train"], counts["val"], counts["test"]]
        )
        split.loc[order] = labels
    return split


def filter_demos(
    demos: DemoSet, flagged: dict[str, str], params: FilterParams, rng: np.random.Generator
) -> tuple[DemoSet, dict[str, Any]]:
    """Drop invalid demos and assign splits.

    demos: world-mm DemoSet with trajectories; flagged: demo_id → reason from perception
    (may name unknown demos: reported, ignored). Returns the kept demos (split assigned or
    honoured) and the report: every dropped demo with reason (and z-scores), counts per task,
    reason and split that add up to the input.
    """
    if demos.trajectories is None:
        raise ValueError("filter_demos: the input DemoSet has no trajectories")
    index = demos.index
    assigned = index["split"] != "unassigned"
    honour = bool(assigned.all()) and len(index) > 0
    if assigned.any() and not honour:
        row = int(np.flatnonzero(~assigned.to_numpy())[0])
        raise ValueError(
            f"index: row {row} (demo {index['demo_id'].iloc[row]!r}) has split "
            "'unassigned' while other rows are assigned; expected all or none"
        )
    traj = demos.trajectories.sort_values(["demo_id", "step"], kind="stable")
    first = traj.groupby("demo_id", sort=False)[["x", "y", "z"]].first()
    last = traj.groupby("demo_id", sort=False)[["x", "y", "z"]].last()
    drops: list[Drop] = []
    per_task: dict[str, Any] = {}
    for task in demos.tasks:
        rows = index[index["task"] == task].sort_values("demo_id", kind="stable")
        alive = []
        for demo_id, n_steps in zip(rows["demo_id"], rows["n_steps"], strict=True):
            if n_steps < params.min_steps:
                drops.append(
                    Drop(
                        demo_id,
                        task,
                        "too_short",
                        f"{n_steps} steps < min_steps {params.min_steps}",
                        n_steps,
                    )
                )
            elif demo_id in flagged:
                drops.append(Drop(demo_id, task, "flagged_upstream", flagged[demo_id], n_steps))
            else:
                alive.append(demo_id)
        ids = np.asarray(alive, dtype=object)
        found = iterated_outliers(
            first.loc[ids].to_numpy(np.float64), last.loc[ids].to_numpy(np.float64), params
        )
        steps = rows.set_index("demo_id")["n_steps"]
        for k, pass_no, zs, ze in found:
            drops.append(
                Drop(
                    str(ids[k]),
                    task,
                    "outlier",
                    f"start or end point beyond {params.n_sigma:g} sigma ({params.criterion}"
                    f"{', leave-one-out' if params.leave_one_out else ''}) of the task mean in "
                    f"pass {pass_no}",
                    int(steps[ids[k]]),
                    pass_no,
                    tuple(float(v) for v in zs),
                    tuple(float(v) for v in ze),
                )
            )
        per_task[task] = {"n_input": len(rows), "n_passes": max((f[1] for f in found), default=0)}
    dropped_ids = {d.demo_id for d in drops}
    kept = demos.select([d for d in index["demo_id"] if d not in dropped_ids])
    kept_index = kept.index.copy()
    if not honour:
        kept_index["split"] = assign_splits(kept_index, params.split, rng)
    kept = DemoSet(
        index=kept_index, scenes=kept.scenes, trajectories=kept.trajectories, stats=kept.stats
    )
    reasons = ("too_short", "flagged_upstream", "outlier")
    for task, info in per_task.items():
        info["dropped"] = {
            r: sum(1 for d in drops if d.task == task and d.reason == r) for r in reasons
        }
        task_rows = kept_index[kept_index["task"] == task]
        info["n_kept"] = len(task_rows)
        info["splits"] = {s: int((task_rows["split"] == s).sum()) for s in SPLITS}
    unknown = sorted(set(flagged) - set(index["demo_id"]))
    report = {
        "n_input": len(index),
        "n_kept": len(kept_index),
        "n_dropped": len(drops),
        "dropped_by_reason": {r: sum(1 for d in drops if d.reason == r) for r in reasons},
        "splits": {s: int((kept_index["split"] == s).sum()) for s in SPLITS},
        "splits_honoured": honour,
        "criterion": params.criterion,
        "n_sigma": params.n_sigma,
        "tasks": per_task,
        "dropped": [d.to_json() for d in drops],
        "flagged_unknown_demos": unknown,
    }
    return kept, report


def flagged_from_report(report: Any, source: str = "perception report") -> dict[str, str]:
    """demo_id → reason from the perception report's optional `flagged` entry.

    Accepted forms: a list of demo ids, a list of {"demo_id", "reason", "detail"} objects (what
    `stages.fit_poses` writes; "detail" optional), or a mapping demo_id → reason. A missing
    report or entry means no demo is flagged.
    """
    if report is None:
        return {}
    if not isinstance(report, dict):
        raise ValueError(f"{source}: expected a JSON object, got {type(report).__name__}")
    flagged = report.get("flagged", [])
    if isinstance(flagged, dict):
        return {str(k): str(v) for k, v in flagged.items()}
    if not isinstance(flagged, list):
        raise ValueError(
            f"{source}: 'flagged' must be a list or an object, got {type(flagged).__name__}"
        )
    out: dict[str, str] = {}
    for k, item in enumerate(flagged):
        if isinstance(item, str):
            out[item] = "flagged by perception"
        elif isinstance(item, dict) and isinstance(item.get("demo_id"), str):
            reason = str(item.get("reason", "flagged by perception"))
            detail = item.get("detail")
            out[item["demo_id"]] = f"{reason}: {detail}" if detail else reason
        else:
            raise ValueError(
                f"{source}: flagged[{k}]: expected a demo id or an object with "
                f"'demo_id', got {item!r}"
            )
    return out
