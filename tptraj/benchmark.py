"""The assembly benchmark: per-seed params, scoring under the upstream protocol, RESULTS.md.

Protocol (the dataset's published_results.json -> protocol): per test demo, ADE = mean over
ALL padded steps (step 0 included) of ‖p_pred − p_gt‖ in mm and NDQ = mean over steps of
min(‖q̂ − q‖, ‖q̂ + q‖) on unit quaternions (the prediction sign-smoothed first); per
(method, task, seed) the mean over the test demos; then mean and std (ddof = 1) over seeds.
The overall row is the mean of the per-task means (as upstream), its std the std over seeds of
the per-seed mean over tasks.

All functions are pure; benchmarks/assembly/*.py do the file I/O.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterable
from typing import Any

import numpy as np
import pandas as pd

from schemas.params.transformer import TransformerEnsembleParams
from tptraj.geometry import ndq, quat_continuous, quat_normalise

XYZ = ["x", "y", "z"]
QUAT = ["qx", "qy", "qz", "qw"]


def seed_params(bench: dict[str, Any], seed: int) -> dict[str, Any]:
    """The params.yaml of one seed's run folder, from the benchmark's params.yaml content.

    Every section is copied (`benchmark` too: the score stage reads its model list);
    `import_poses.assembly` gets this seed and the benchmark's manifest; `paths` stays as
    written (it is relative to the run folder runs/<seed>/).
    """
    if "benchmark" not in bench:
        raise KeyError("benchmark params: section 'benchmark' is missing")
    seeds = [int(s) for s in bench["benchmark"]["seeds"]]
    if seed not in seeds:
        raise ValueError(f"benchmark params: seed {seed} is not in benchmark.seeds {seeds}")
    listed = list(bench["benchmark"].get("models") or [])
    entries = list(bench.get("models") or {})
    if sorted(listed) != sorted(entries):
        raise ValueError(
            f"benchmark params: benchmark.models {listed} must list exactly the "
            f"entries of section 'models' {entries} (evaluate scores every entry)"
        )
    out = copy.deepcopy(bench)
    imp = out.setdefault("import_poses", {})
    assembly = dict(imp.get("assembly") or {})
    assembly["seed"] = seed
    assembly["manifest"] = bench["benchmark"]["manifest"]
    imp["assembly"] = assembly
    return out


# the entries that make a benchmark's TP-Transformer (a single network or a deep ensemble)
TRANSFORMER_ENTRIES = ("tp_transformer", "tp_transformer_ensemble")


def transformer_name(names: Iterable[str]) -> str:
    """Which of `names` (a `models` section's entries, or a results table's models) is the
    TP-Transformer: exactly one of TRANSFORMER_ENTRIES must be there."""
    listed = sorted(names)
    found = [name for name in TRANSFORMER_ENTRIES if name in listed]
    if len(found) != 1:
        raise ValueError(
            f"models: expected exactly one of {list(TRANSFORMER_ENTRIES)}, got {listed}"
        )
    return found[0]


def transformer_entry(models: dict[str, Any]) -> tuple[str, dict[str, Any], int]:
    """The TP-Transformer of a `models` params section (plain YAML content): its entry name,
    the dict of its network's fields (the entry itself, or an ensemble's `model`; the same
    object, so that updating it updates `models`) and its number of members (1 for a single
    network; an ensemble's `members`, its schema default where the entry leaves it out)."""
    name = transformer_name(models)
    entry = models[name]
    if name == "tp_transformer":
        return name, entry, 1
    members = entry.get("members", TransformerEnsembleParams.model_fields["members"].default)
    return name, entry.setdefault("model", {}), int(members)


def demo_scores(
    pred: pd.DataFrame, truth: pd.DataFrame, has_orientation: dict[str, bool]
) -> pd.DataFrame:
    """ADE (mm) and NDQ per demo.

    pred, truth: TrajectoryRow tables in world mm, the same demos and the same steps per demo;
    has_orientation: demo_id -> whether the gripper orientation is known (NDQ is NaN where it
    is not: "not applicable", never 0). Returns columns demo_id, n_steps, ade_mm, ndq.
    """
    rows = []
    p_groups = dict(tuple(pred.groupby("demo_id", sort=False)))
    for demo, gt in truth.groupby("demo_id", sort=False):
        if demo not in p_groups:
            raise ValueError(f"demo_scores: no prediction for test demo {demo!r}")
        gt = gt.sort_values("step")
        pr = p_groups[demo].sort_values("step")
        if len(pr) != len(gt) or not np.array_equal(pr["step"].to_numpy(), gt["step"].to_numpy()):
            raise ValueError(
                f"demo_scores: demo {demo!r}: prediction has {len(pr)} steps, "
                f"ground truth {len(gt)} (expected the same steps)"
            )
        err = np.linalg.norm(pr[XYZ].to_numpy(np.float64) - gt[XYZ].to_numpy(np.float64), axis=1)
        score = math.nan
        if has_orientation[str(demo)]:
            q_pred = quat_continuous(quat_normalise(pr[QUAT].to_numpy(np.float64)))
            score = float(np.mean(ndq(q_pred, quat_normalise(gt[QUAT].to_numpy(np.float64)))))
        rows.append(
            {"demo_id": str(demo), "n_steps": len(gt), "ade_mm": float(np.mean(err)), "ndq": score}
        )
    return pd.DataFrame(rows, columns=["demo_id", "n_steps", "ade_mm", "ndq"])


def _mean_std(values: np.ndarray) -> dict[str, float | int | None]:
    values = np.asarray(values, dtype=np.float64)
    if len(values) == 0 or np.isnan(values).any():
        return {"mean": None, "std": None, "n_seeds": len(values)}
    std = float(np.std(values, ddof=1)) if len(values) > 1 else None
    return {"mean": float(np.mean(values)), "std": std, "n_seeds": len(values)}


def aggregate(per_demo: pd.DataFrame) -> dict[str, Any]:
    """Protocol aggregation of per-demo scores.

    per_demo: columns model, task, seed, demo_id, ade_mm, ndq (NaN ndq = not applicable).
    Returns {model: {"tasks": {task: {"ade_mm": {...}, "ndq": {...}, "per_seed": {...}}},
    "overall": {...}}} where each {...} is mean, std (ddof=1, None for one seed), n_seeds.
    Every model must cover the same seeds for every task.
    """
    need = ["model", "task", "seed", "demo_id", "ade_mm", "ndq"]
    missing = [c for c in need if c not in per_demo.columns]
    if missing:
        raise ValueError(f"aggregate: missing column {missing[0]!r} (expected {need})")
    per_seed = per_demo.groupby(["model", "task", "seed"])[["ade_mm", "ndq"]].mean().reset_index()
    out: dict[str, Any] = {}
    for model, m in per_seed.groupby("model", sort=True):
        seeds = sorted(int(s) for s in m["seed"].unique())
        tasks: dict[str, Any] = {}
        for task, g in m.groupby("task", sort=True):
            if (task_seeds := sorted(int(s) for s in g["seed"])) != seeds:
                raise ValueError(
                    f"aggregate: model {model!r} task {task!r} has seeds {task_seeds}, "
                    f"other tasks have {seeds}"
                )
            g = g.sort_values("seed")
            n_demos = per_demo[(per_demo["model"] == model) & (per_demo["task"] == task)]
            tasks[str(task)] = {
                "ade_mm": _mean_std(g["ade_mm"].to_numpy()),
                "ndq": _mean_std(g["ndq"].to_numpy()),
                "per_seed": {
                    str(int(s)): {"ade_mm": float(a), "ndq": None if np.isnan(q) else float(q)}
                    for s, a, q in zip(g["seed"], g["ade_mm"], g["ndq"], strict=True)
                },
                "n_test_demos_per_seed": int(n_demos.groupby("seed").size().max()),
            }
        overall_seed = m.groupby("seed")[["ade_mm", "ndq"]].mean()
        out[str(model)] = {
            "tasks": tasks,
            "overall": {
                "ade_mm": _mean_std(overall_seed["ade_mm"].to_numpy()),
                "ndq": _mean_std(overall_seed["ndq"].to_numpy()),
                "rule": "mean of the per-task means; std over seeds of the per-seed task mean",
            },
        }
    return out


# --- RESULTS.md -----------------------------------------------------------------------------

# our model names -> the published method they correspond to
PUBLISHED_NAME = {
    "tp_transformer": "TP-Transformer",
    "tp_transformer_ensemble": "TP-Transformer",
    "tppromp": "TP-ProMP",
    "tpgmm": "TP-GMM",
}


def _fmt(stat: dict[str, Any] | None, digits: int) -> str:
    if stat is None or stat.get("mean") is None:
        return "n/a"
    if stat.get("std") is None:
        return f"{stat['mean']:.{digits}f}"
    return f"{stat['mean']:.{digits}f} ± {stat['std']:.{digits}f}"


def published_row(published: dict[str, Any], method: str, k: int) -> dict[str, str]:
    """Published ADE per action + mean, and mean NDQ, for one method at K (strings, '—' if none)."""
    ks = published["exp2_ade_mm_mean_over_actions"]["K"]
    row = {"action_0": "—", "action_1": "—", "action_2": "—", "mean": "—", "ndq": "—"}
    if k not in ks:
        return row
    i = ks.index(k)
    per_action = published["exp2_ade_mm_per_action_mean_std"].get(method)
    if per_action:
        for task, values in per_action.items():
            mean, std = values[i]
            row[task] = f"{mean:.1f} ± {std:.1f}"
    if method in published["exp2_ade_mm_mean_over_actions"]:
        row["mean"] = f"{published['exp2_ade_mm_mean_over_actions'][method][i]:.1f}"
    if method in published["exp2_ndq_mean_over_actions"]:
        row["ndq"] = f"{published['exp2_ndq_mean_over_actions'][method][i]:.3f}"
    return row


def render_results(
    results: dict[str, Any], published: dict[str, Any], manifest: str, k: int
) -> str:
    """RESULTS.md text from `aggregate` output (+ its 'meta') and published_results.json."""
    models = results["models"]
    tasks = sorted({t for m in models.values() for t in m["tasks"]})
    seeds = results["meta"]["seeds"]
    lines = [
        "# Assembly benchmark results",
        "",
        "Generated by `benchmarks/assembly/make_results.py` from `results.json`; do not edit.",
        "",
        f"Manifest `{manifest}` (K = {k} training demos per sub-task, 3 validation, 3 test), "
        f"seeds {', '.join(str(s) for s in seeds)}. ADE in mm over all padded steps "
        "(step 0 included), NDQ over all steps; per seed the mean over the test demos, then "
        "mean ± std (ddof = 1) over seeds. The overall column is the mean of the per-task means, "
        "to two decimals, so that a few hundredths above or below a bar stay visible.",
        "",
        "**Protocol difference.** Our models, the transformer included, predict the whole "
        "trajectory open-loop from the initial (overhead ZED) scene only. The published "
        "TP-Transformer re-anchors on the *true* gripper pose and the wrist-camera object "
        "detections at every capture (steps 0 and about 33/96/115), so its numbers use more "
        "information than ours. The published TP-GMM / TP-ProMP use the ZED poses of the four "
        "objects plus a global frame, as ours do.",
        "",
        "| method | " + " | ".join(f"{t} ADE" for t in tasks) + " | mean ADE | mean NDQ |",
        "|---|" + "---|" * (len(tasks) + 2),
    ]
    for name in sorted(models):
        m = models[name]
        cells = [_fmt(m["tasks"].get(t, {}).get("ade_mm"), 1) for t in tasks]
        lines.append(
            f"| ours: {name} | "
            + " | ".join(cells)
            + f" | {_fmt(m['overall']['ade_mm'], 2)} | {_fmt(m['overall']['ndq'], 3)} |"
        )
    for method in ("TP-Transformer", "TP-ProMP", "TP-GMM", "CNEP", "CNMP"):
        row = published_row(published, method, k)
        lines.append(
            f"| published: {method} | "
            + " | ".join(row.get(t, "—") for t in tasks)
            + f" | {row['mean']} | {row['ndq']} |"
        )
    ref = published.get("reference_no_task_parameter_baseline_computed_here")
    if ref and k in ref["K"]:
        i = ref["K"].index(k)
        per = ref.get("ade_mm_per_action_K15", {}) if k == 15 else {}
        lines.append(
            "| reference (dataset README): per-step mean | "
            + " | ".join(f"{per[t]:.1f}" if t in per else "—" for t in tasks)
            + f" | {ref['ade_mm_mean_over_actions'][i]:.1f} | "
            f"{ref['ndq_mean_over_actions'][i]:.3f} |"
        )
    lines.append("")
    for name, per_seed in sorted(results["meta"].get("hull_position_residual", {}).items()):
        chosen = " / ".join(f"{per_seed[str(s)]:g}" for s in seeds if str(s) in per_seed)
        lines.append(
            f"`{name}` chose its hull position residual on the validation demos after "
            f"training: {chosen} (seeds in the order above; 1: the positions as predicted)."
        )
    lines += [
        "Our counterparts of the published methods: "
        + ", ".join(
            f"`{ours}` ↔ {theirs}" for ours, theirs in PUBLISHED_NAME.items() if ours in models
        )
        + ".",
        "Published values are mean ± std over 5 seeds as transcribed in the dataset's "
        "`published_results.json` (per-action NDQ is not reported upstream).",
        "",
    ]
    notes = results["meta"].get("notes", [])
    if notes:
        lines += ["## Notes", ""] + [f"- {n}" for n in notes] + [""]
    return "\n".join(lines)
