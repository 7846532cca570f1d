"""TP-Transformer speed benchmark: the `thesis` preset against the CPU `default`.

    python -m benchmarks.transformer [--normalised DIR --augmented DIR]
                                     [--budget-default 300 --budget-thesis 1800] [--quick]

(from the repository root: the synthetic fallback imports tests/test_transformer.py)

For each preset: seconds per epoch, the validation-ADE-vs-wall-time curve within its
budget (both curves saved as one PNG), the time the default needs to reach the thesis
preset's best validation ADE, and inference latency (one trajectory end to end through
`predict`, the network alone, and batched trajectories per second). The goal (issue 5):
within 5 min the default reaches a val ADE at least as good as the thesis preset in 30 min.

Data: the pipeline's `data/augmented` (train) and `data/normalised` (val, stats) when they
exist; otherwise the synthetic two-task set of tests/test_transformer.py at the thesis's
scale (90 train demos, 120 and 150 steps). Results go to --out (.json, .png, and one .json
per preset as soon as it is done).

Measured 2026-12-13 22:14-22:51, the pipeline's data (891 augmented train demos, 12 val
demos, 131-208 steps), torch 2.13, 2 threads, machine otherwise quiet; default = params.yaml's
entry at the time (50-epoch cosine schedule, batch 32, output: pose), stopped by the budget:

| preset  | params  | s/ep | epochs | best val | 1 traj ms: tables/arrays/net | fp32/bf16/tables   |
|---------|---------|------|--------|----------|------------------------------|--------------------|
| default | 235,271 | 7.6  | 40     | 43.4 mm  | 6.02 / 1.73 / 1.65           | 2338 / 2782 / 1646 |
| thesis  | 838,791 | 43.1 | 42     | 129.7 mm | 10.59 / 4.54 / 4.04          | 211 / 362 / 208    |

(last column: batched trajectories per second)

The default reached the thesis preset's best (129.7 mm after 1800 s) after 15 s and ended at
43.4 mm: the thesis preset makes one Adam step per full-batch epoch, 42 steps in 30 min.
Latency is for one 159-step trajectory; batched = 5,000 new arrangements of one task through
`predict_arrays` (bfloat16 moved positions by at most 4.1 mm), or the validation scenes
repeated through `predict` ("tables"). Results: benchmarks/results/transformer.{json,png}.

Batched ≥ 5,000 traj/s is not reached on 2 cores, and float32 cannot reach it at this size:
one 150-step trajectory costs ≈ 36 MFLOP once the scene-independent first block is cached
(decoder layer 0: cross-attention 2.5 + feed-forward 9.8; layer 1: self-attention projections
4.9 + scores 5.8 + cross-attention 2.5 + feed-forward 9.8; encoder and head < 1), so 5,000/s
needs 180 GFLOP/s sustained. This machine's float32 GEMM gives 321 GFLOP/s on 4096² but only
90 GFLOP/s on the model's shapes ((76,800 × 64) @ (64 × 256): memory-bound), a ceiling of
≈ 2,500 traj/s before the element-wise work; bfloat16 GEMM gives 195 GFLOP/s there (≈ 5,400
traj/s for the matrix products alone). torch.compile (inductor) gave 2,630 (fp32) and 3,935
(bf16) traj/s in a side test, still short; it needs a C++ compiler, so it is not used.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from schemas.params.transformer import TransformerParams
from tptraj import io
from tptraj.cli import positive_int
from tptraj.data import POSE, DemoSet, read_stats
from tptraj.models.transformer import TPTransformer, count_parameters
from tptraj.models.transformer.policy import encode
from tptraj.prep.normalise import fit_stats


def load_data(args: argparse.Namespace) -> tuple[DemoSet, DemoSet, str]:
    norm, aug = Path(args.normalised), Path(args.augmented)
    if (norm / "stats.json").exists():
        stats = read_stats(norm / "stats.json")
        normalised = DemoSet.read(norm, stats)
        train = (
            DemoSet.read(aug, stats).split("train")
            if (aug / "index.parquet").exists()
            else normalised.split("train")
        )
        return train, normalised.split("val"), f"{aug} + {norm}"
    from tests.test_transformer import synthetic_demos

    rng = np.random.default_rng(0)
    per_task, lengths = (
        (10, {"pick": 60, "stack": 75}) if args.quick else (45, {"pick": 120, "stack": 150})
    )
    train_w = synthetic_demos(per_task, rng, "train", prefix="t", lengths=lengths)
    val_w = synthetic_demos(max(3, per_task // 5), rng, "val", prefix="v", lengths=lengths)
    assert train_w.trajectories is not None
    stats = fit_stats(train_w.trajectories)
    return (
        train_w.to_normalised(stats),
        val_w.to_normalised(stats),
        f"synthetic ({len(train_w)} train demos, steps {lengths})",
    )


def train_preset(
    preset: str, budget_s: float, train: DemoSet, val: DemoSet, seed: int
) -> tuple[TPTransformer, list[dict[str, float | None]]]:
    # "default" = what the pipeline trains: params.yaml's models.tp_transformer when it names
    # the default preset; the budget decides when to stop, patience is lifted so early
    # stopping does not
    entry: dict[str, object] = {"preset": preset}
    if preset == "default" and Path("params.yaml").exists():
        configured = (io.read_params_file().get("models") or {}).get("tp_transformer") or {}
        if configured.get("preset", "default") == "default":
            entry = {**configured, "preset": "default"}
    params = TransformerParams.model_validate({**entry, "time_budget_s": budget_s})
    params = params.model_copy(update={"patience": params.max_epochs})
    model = TPTransformer(params).fit(train, val, np.random.default_rng(seed))
    return model, model.history_


def _median_ms(fn: Callable[[], object], repeats: int = 50) -> float:
    for _ in range(3):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def latency(model: TPTransformer, val: DemoSet, n_batch: int) -> dict[str, float]:
    """Inference speed of a fitted model on the validation scenes (world units in and out).

    single_*: one trajectory — through `predict` (tables), through `predict_arrays` (the
    array fast path) and the network's forward alone; batched_*: n_batch scenes of one task,
    through `predict_arrays` in float32 and bfloat16, and through `predict` (tables, tasks
    mixed); bf16_max_dev_mm: the largest position difference bfloat16 makes on that batch.
    """
    world = val.to_world().without_trajectories()
    one = world.select(world.demo_ids[:1])
    first = one.index.iloc[0]
    scene = one.scenes[one.scenes["demo_id"] == first["demo_id"]]
    poses = scene[POSE].to_numpy(np.float64)  # (O, 7)
    types = list(scene["object_type"])
    task, steps = str(first["task"]), int(first["n_steps"])
    b = encode(one.to_normalised(model.stats_), model.vocab_)  # type: ignore[arg-type]

    def network() -> object:
        with torch.inference_mode():
            return model.net_(b.objects, b.object_mask, b.queries, b.step_mask)

    out = {
        "single_predict_ms": _median_ms(lambda: model.predict(one)),
        "single_arrays_ms": _median_ms(lambda: model.predict_arrays(poses, types, task, steps)),
        "single_network_ms": _median_ms(network),
        "steps": steps,
        "batched_n": n_batch,
    }
    # a batch of new arrangements: the first scene's objects moved by up to ±50 mm in x, y
    rng = np.random.default_rng(0)
    batch = np.repeat(poses[None], n_batch, axis=0)
    batch[..., :2] += rng.uniform(-50.0, 50.0, (n_batch, len(types), 2))
    results = {}
    for precision in ("float32", "bfloat16"):
        model.predict_arrays(batch[:256], types, task, steps, precision=precision)  # warm-up
        t0 = time.perf_counter()
        results[precision] = model.predict_arrays(batch, types, task, steps, precision=precision)
        out[f"batched_{precision}_traj_per_s"] = n_batch / (time.perf_counter() - t0)
    dev = np.linalg.norm(results["bfloat16"][..., :3] - results["float32"][..., :3], axis=-1)
    out["bf16_max_dev_mm"] = float(dev.max())
    # through the tables: the validation scenes repeated under new ids
    reps = int(np.ceil(n_batch / len(world)))
    index = pd.concat(
        [world.index.assign(demo_id=world.index["demo_id"] + f"_{r}") for r in range(reps)],
        ignore_index=True,
    ).iloc[:n_batch]
    scenes = pd.concat(
        [world.scenes.assign(demo_id=world.scenes["demo_id"] + f"_{r}") for r in range(reps)],
        ignore_index=True,
    )
    scenes = scenes[scenes["demo_id"].isin(set(index["demo_id"]))]
    big = DemoSet(index, scenes)
    t0 = time.perf_counter()
    model.predict(big)
    out["batched_predict_traj_per_s"] = n_batch / (time.perf_counter() - t0)
    return out


def first_time_below(history: list[dict[str, float | None]], target: float) -> float | None:
    for h in history:
        if h["val_ade_mm"] is not None and h["val_ade_mm"] <= target:
            return h["time_s"]
    return None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--normalised", default="data/normalised")
    ap.add_argument("--augmented", default="data/augmented")
    ap.add_argument("--budget-default", type=float, default=300.0)
    ap.add_argument("--budget-thesis", type=float, default=1800.0)
    ap.add_argument("--quick", action="store_true", help="30 s / 60 s budgets, a small set")
    ap.add_argument("--threads", type=positive_int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="reports/benchmark_transformer")
    args = ap.parse_args()
    if args.quick:
        args.budget_default, args.budget_thesis = 30.0, 60.0
    torch.set_num_threads(args.threads)
    train, val, source = load_data(args)
    print(
        f"data: {source}; {len(train)} train / {len(val)} val demos; {args.threads} threads",
        flush=True,
    )

    results: dict[str, dict[str, object]] = {}
    curves = {}
    for preset, budget in (("default", args.budget_default), ("thesis", args.budget_thesis)):
        model, hist = train_preset(preset, budget, train, val, args.seed)
        ades = [h["val_ade_mm"] for h in hist if h["val_ade_mm"] is not None]
        lat = latency(model, val, 500 if args.quick else 5000)
        results[preset] = {
            "budget_s": budget,
            "epochs": len(hist),
            "s_per_epoch": float(hist[-1]["time_s"] or 0) / len(hist),
            "best_val_ade_mm": min(ades),
            "final_val_ade_mm": ades[-1],
            "parameters": count_parameters(model.net_),
            **lat,
        }
        curves[preset] = hist
        print(f"{preset:8s} {results[preset]}", flush=True)
        # each preset's result as soon as it exists: a later failure keeps the earlier ones
        partial = Path(f"{args.out}.{preset}.json")
        partial.parent.mkdir(parents=True, exist_ok=True)
        io.write_json({"result": results[preset], "history": hist}, partial)

    target = float(results["thesis"]["best_val_ade_mm"])  # type: ignore[arg-type]
    reach = first_time_below(curves["default"], target)
    thesis_epoch = float(results["thesis"]["s_per_epoch"])  # type: ignore[arg-type]
    default_epoch = float(results["default"]["s_per_epoch"])  # type: ignore[arg-type]
    ratio = thesis_epoch / default_epoch
    verdict = float(results["default"]["best_val_ade_mm"]) <= target  # type: ignore[arg-type]
    summary = {
        "data": source,
        "threads": args.threads,
        "presets": results,
        "target_val_ade_mm": target,
        "default_time_to_target_s": reach,
        "thesis_over_default_s_per_epoch": ratio,
        "goal_met": verdict,
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    io.write_json(summary, out.with_suffix(".json"))
    plot(curves, target, out.with_suffix(".png"))
    print(json.dumps({k: v for k, v in summary.items() if k != "presets"}, indent=1))
    print(
        "\n| preset | params | budget s | epochs | s/epoch | best val ADE mm | 1-traj ms "
        "predict / arrays / network | batched traj/s fp32 / bf16 / tables |\n"
        "|---|---|---|---|---|---|---|---|"
    )
    for preset, r in results.items():
        print(
            f"| {preset} | {r['parameters']:,} | {r['budget_s']:.0f} | {r['epochs']} | "
            f"{r['s_per_epoch']:.3f} | {r['best_val_ade_mm']:.2f} | "
            f"{r['single_predict_ms']:.2f} / {r['single_arrays_ms']:.2f} / "
            f"{r['single_network_ms']:.2f} | {r['batched_float32_traj_per_s']:,.0f} / "
            f"{r['batched_bfloat16_traj_per_s']:,.0f} / {r['batched_predict_traj_per_s']:,.0f} |"
        )


def plot(curves: dict[str, list[dict[str, float | None]]], target: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for preset, hist in curves.items():
        t = [float(h["time_s"] or 0) for h in hist if h["val_ade_mm"] is not None]
        v = [float(h["val_ade_mm"] or 0) for h in hist if h["val_ade_mm"] is not None]
        ax.plot(t, v, label=preset)
    ax.axhline(target, color="grey", ls="--", lw=0.8, label="thesis preset's best")
    ax.set(
        xlabel="wall time (s)",
        ylabel="validation ADE (mm)",
        yscale="log",
        title="TP-Transformer: thesis preset vs CPU default",
    )
    ax.legend()
    fig.tight_layout()
    io.write_figures({path.name: fig}, path.parent, dpi=120)


if __name__ == "__main__":
    main()
