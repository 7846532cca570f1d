"""The K sweep of issue 7: the assembly benchmark at K = 1, 2, 5, 10 training demos per sub-task.

    python benchmarks/assembly/k_sweep.py [--ks 1,2,5,10] [--seeds 9871] [--collect-only]

Run from the project root, alone on the machine (two trainings on 2 cores slow each other
~8x), preferably in a clone: the per-seed `runs/` folders are shared by every K. For each K it
sets `benchmark.manifest: n{K}_v3t3` and `benchmark.seeds` in params.yaml and scales the
TP-Transformer's (an ensemble's: its members') `max_epochs` / `warmup_epochs` (patience =
max_epochs) so that every K gets as many optimizer steps as the committed K = 15 entry: an
epoch at K = 1 is 2 batches, at K = 15 16, so a fixed epoch count would give K = 1 an eighth
of the training. Then it runs `dvc repro benchmarks/assembly/dvc.yaml` and keeps
`k_sweep/results_n{K}.json`. params.yaml, dvc.lock, results.json and RESULTS.md are restored
afterwards (also on failure), so the committed K = 15 results stay; the next `dvc repro`
recomputes what the sweep replaced.

Finally (and alone with --collect-only) it writes `k_sweep/K_SWEEP.md` from every
`k_sweep/results_n*.json` plus the committed K = 15 `results.json`.
"""

from __future__ import annotations

import argparse
import copy
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from tptraj import io
from tptraj.benchmark import aggregate, transformer_entry, transformer_name

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
OUT = HERE / "k_sweep"
N_TASKS = 3  # action_0..2: every manifest lists K train demos per sub-task
RESTORED = ("params.yaml", "dvc.lock", "results.json", "RESULTS.md")
EPOCH_KEYS = ("max_epochs", "warmup_epochs", "patience")  # what the sweep scales per K


def scaled_epochs(entry: dict, copies: int, k: int, k_ref: int = 15) -> tuple[int, int]:
    """(max_epochs, warmup_epochs) giving K as many optimizer steps as `entry` gives K_ref."""
    batch = int(entry["batch_size"])
    steps_ref = int(entry["max_epochs"]) * math.ceil(N_TASKS * k_ref * (copies + 1) / batch)
    per_epoch = math.ceil(N_TASKS * k * (copies + 1) / batch)
    epochs = round(steps_ref / per_epoch)
    warmup = round(int(entry["warmup_epochs"]) * epochs / int(entry["max_epochs"]))
    return epochs, warmup


def run_k(params: dict, k: int, seeds: list[int]) -> None:
    sweep = copy.deepcopy(params)
    sweep["benchmark"]["manifest"] = f"n{k}_v3t3"
    sweep["benchmark"]["seeds"] = seeds
    _, entry, _ = transformer_entry(sweep["models"])  # updated in place
    epochs, warmup = scaled_epochs(entry, int(params["augment"]["copies"]), k)
    # patience = epochs: no early stop, so every K trains the same number of steps
    entry.update(zip(EPOCH_KEYS, (epochs, warmup, epochs), strict=True))
    (HERE / "params.yaml").write_text(yaml.safe_dump(sweep, sort_keys=False))
    print(f"K={k}: seeds {seeds}, transformer {epochs} epochs (warm-up {warmup})", flush=True)
    # the stages run `python -m stages...`: this interpreter's venv must come first on PATH
    path = os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")])
    env = {**os.environ, "DVC_NO_ANALYTICS": "1", "PATH": path}
    subprocess.run(
        [sys.executable, "-m", "dvc", "repro", "benchmarks/assembly/dvc.yaml"],
        cwd=ROOT,
        env=env,
        check=True,
    )
    results = io.read_json(HERE / "results.json")
    results["meta"]["transformer_epochs"] = {"max_epochs": epochs, "warmup_epochs": warmup}
    io.write_json(results, OUT / f"results_n{k}.json")


def on_seeds(results: dict, seeds: list[int]) -> dict:
    """`results` re-aggregated over a subset of its seeds, by the protocol's own rule."""
    rows = [
        {
            "model": name,
            "task": task,
            "seed": seed,
            "demo_id": "per-seed mean",
            "ade_mm": entry["per_seed"][str(seed)]["ade_mm"],
            "ndq": np.nan
            if entry["per_seed"][str(seed)]["ndq"] is None
            else entry["per_seed"][str(seed)]["ndq"],
        }
        for name, model in results["models"].items()
        for task, entry in model["tasks"].items()
        for seed in seeds
    ]
    return {"meta": {**results["meta"], "seeds": seeds}, "models": aggregate(pd.DataFrame(rows))}


def transformer_settings(results: dict) -> dict | None:
    """The run's TP-Transformer settings without the keys the sweep scales per K: its network's
    fields, its entry name and members, and an ensemble's other keys (`member_overrides`,
    `parallel_members`; None: a run from before make_results.py recorded the models' params)."""
    models = copy.deepcopy(results["meta"].get("models"))
    if models is None:
        return None
    name, entry, members = transformer_entry(models)
    settings = {k: v for k, v in entry.items() if k not in EPOCH_KEYS}
    # a single network's entry is the network itself, already in `settings`
    ensemble = (
        {}
        if name == "tp_transformer"
        else {k: v for k, v in models[name].items() if k not in ("model", "members")}
    )
    return {**settings, **ensemble, "entry": name, "members": members}


def settings_note(settings: dict | None, reference: dict | None) -> str:
    """How a row's transformer settings compare with the committed K = 15 run's."""
    if settings is None or reference is None:
        return "not recorded"
    changed = sorted(
        k for k in settings.keys() | reference.keys() if settings.get(k) != reference.get(k)
    )
    return (
        "same" if not changed else "differ: " + ", ".join(f"{k}={settings.get(k)}" for k in changed)
    )


def cell(stat: dict) -> str:
    if stat["n_seeds"] > 1:
        return f"{stat['mean']:.1f} ± {stat['std']:.1f}"
    return f"{stat['mean']:.1f}"


def render(rows: list[tuple[int, dict]], committed_epochs: int) -> str:
    """rows: (K, results) in table order, the committed K = 15 run last; committed_epochs:
    params.yaml's transformer epochs."""
    models = sorted(rows[-1][1]["models"])
    lines = [
        "# Assembly benchmark: ADE against the number of training demos K",
        "",
        "Generated by `benchmarks/assembly/k_sweep.py` from `k_sweep/results_n*.json` and the "
        "committed K = 15 `results.json`; do not edit. Mean ADE in mm over the three sub-tasks "
        "(open-loop, protocol of RESULTS.md); ± is the std over seeds where there are several. "
        "The K = 15 run is also shown on the sweep's seeds, for a like-for-like comparison. "
        "The last column compares each row's transformer settings (epochs aside) with the "
        'committed K = 15 run\'s; "not recorded": a run from before results.json recorded them.',
        "",
        "| K | seeds | "
        + " | ".join(models)
        + " | transformer − best other | transformer settings |",
        "|---|---|" + "---|" * len(models) + "---|---|",
    ]
    reference = transformer_settings(rows[-1][1])
    for k, results in rows:
        res = results["models"]
        ade = {m: res[m]["overall"]["ade_mm"]["mean"] for m in models}
        transformer = transformer_name(ade)
        best_other = min(v for m, v in ade.items() if m != transformer)
        edge = ade[transformer] - best_other
        seeds = ",".join(str(s) for s in results["meta"]["seeds"])
        row = [str(k), seeds, *(cell(res[m]["overall"]["ade_mm"]) for m in models)]
        note = settings_note(transformer_settings(results), reference)
        lines.append("| " + " | ".join(row) + f" | {edge:+.1f} | {note} |")
    epochs = {  # one entry per K (K = 15 may appear twice)
        k: r["meta"].get("transformer_epochs", {}).get("max_epochs", committed_epochs)
        for k, r in rows
    }
    lines += [
        "",
        "Transformer epochs per K (same optimizer steps as K = 15): "
        + ", ".join(f"K={k}: {e}" for k, e in epochs.items()),
    ]
    chosen = {  # the transformer's hull residual, chosen per seed on its validation demos
        k: " / ".join(f"{v:g}" for v in per_seed.values())
        for k, r in rows
        for name, per_seed in r["meta"].get("hull_position_residual", {}).items()
        if name == transformer_name(r["models"])
    }
    if chosen:
        lines += [
            "",
            "Hull position residual chosen on the validation demos, per seed "
            "(1: the positions as predicted): "
            + ", ".join(f"K={k}: {c}" for k, c in chosen.items()),
        ]
    lines.append("")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ks", default="1,2,5,10")
    ap.add_argument("--seeds", default="9871", help="comma-separated seeds of the manifests")
    ap.add_argument("--collect-only", action="store_true")
    args = ap.parse_args()
    OUT.mkdir(exist_ok=True)
    if not args.collect_only:
        saved = {name: (HERE / name).read_bytes() for name in RESTORED if (HERE / name).exists()}
        params = yaml.safe_load(saved["params.yaml"])
        try:
            for k in (int(v) for v in args.ks.split(",")):
                run_k(params, k, [int(s) for s in args.seeds.split(",")])
        finally:
            for name, content in saved.items():
                (HERE / name).write_bytes(content)
    swept = {
        int(p.stem.removeprefix("results_n")): io.read_json(p) for p in OUT.glob("results_n*.json")
    }
    committed = io.read_json(HERE / "results.json")
    rows = sorted(swept.items())
    sweep_seeds = sorted({s for _, r in rows for s in r["meta"]["seeds"]})
    if sweep_seeds and sweep_seeds != committed["meta"]["seeds"]:
        rows.append((15, on_seeds(committed, sweep_seeds)))
    rows.append((15, committed))
    with io.atomic_open(OUT / "K_SWEEP.md", "w", encoding="utf-8", newline="") as handle:
        params = yaml.safe_load((HERE / "params.yaml").read_text())
        handle.write(render(rows, int(transformer_entry(params["models"])[1]["max_epochs"])))
    print(f"k_sweep: wrote {OUT / 'K_SWEEP.md'}")


if __name__ == "__main__":
    main()
