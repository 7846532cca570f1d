"""Where the assembly benchmark's errors come from: timing or path (issue 7).

    python benchmarks/assembly/error_anatomy.py [--runs benchmarks/assembly/runs]

Reads each seed's test predictions (`runs/<seed>/eval/predictions.parquet`) and world-unit
ground truth (`runs/<seed>/data/aligned`) after `dvc repro benchmarks/assembly/dvc.yaml`, and
splits every model's position error with `tptraj.diagnostics.timing_and_path`: the ADE; the path
error (distance from each predicted point to the nearest point of the true path, i.e. what is
left when timing is forgiven); and, while the gripper moves, the error's component along and
across the direction of motion. Means over the 3 sub-tasks of the per-task means over test
demos, then over seeds (the protocol's order). Reporting only: nothing here is tuned on it.

Measured 2026-12-15 on the committed K = 15 run (5 seeds; the transformer an ensemble of two
d_model-128, 1 + 1-layer, stride-2 networks), in mm (earlier transformers: one stride-1 network
13.5 / 7.4 / 13.8 / 7.4; 2 + 2 layers with `modeling.dropout` 14.0 / 7.5 / 14.6 / 7.6; with
torch's dropout 13.4 / 7.1 / 14.1 / 7.4):

| model                   | ADE  | path | along-track | cross-track |
|-------------------------|------|------|-------------|-------------|
| ridge_select            | 12.5 | 5.6  | 14.3        | 5.6         |
| tp_transformer_ensemble | 13.3 | 7.2  | 13.9        | 7.1         |
| ridge                   | 13.8 | 6.3  | 15.6        | 6.5         |
| tpgmm                   | 28.2 | 14.4 | 28.4        | 20.9        |
| tppromp                 | 30.8 | 16.8 | 27.9        | 21.3        |
| kmp                     | 35.1 | 16.4 | 35.2        | 26.0        |
| frame_mean              | 49.9 | 30.9 | 32.2        | 41.1        |
| mean                    | 66.0 | 36.7 | 35.0        | 48.2        |

The ADE column reproduces RESULTS.md. For the three best models, about half of the error or
more is timing: their predicted points lie 5.5–7.5 mm from the true path, but while the gripper
moves they run ahead of or behind the demonstrator by 14–16 mm along it, twice the error across
it. Within a phase, the demonstrator's speed is not fixed by the phase-aligned data, and an
open-loop model can predict it only as far as the scene determines it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from tptraj.data import DemoSet
from tptraj.diagnostics import timing_and_path

HERE = Path(__file__).resolve().parent
XYZ = ["x", "y", "z"]
COLUMNS = ["ade_mm", "path_mm", "along_mm", "cross_mm"]


def seed_anatomy(predictions: pd.DataFrame, truth: DemoSet) -> pd.DataFrame:
    """Per model and task, the mean over test demos of `timing_and_path` (world mm)."""
    assert truth.trajectories is not None
    true = {str(d): g.sort_values("step") for d, g in truth.trajectories.groupby("demo_id")}
    task = dict(zip(truth.index["demo_id"], truth.index["task"], strict=True))
    rows = []
    for (model, demo), pred in predictions.groupby(["model", "demo_id"]):
        ref = true[str(demo)]
        pred = pred.sort_values("step")
        if not np.array_equal(pred["step"].to_numpy(), ref["step"].to_numpy()):
            raise ValueError(f"predictions: model {model!r}, demo {demo!r}: steps differ")
        split = timing_and_path(pred[XYZ].to_numpy(), ref[XYZ].to_numpy())
        rows.append({"model": model, "task": task[str(demo)], **split})
    return pd.DataFrame(rows).groupby(["model", "task"])[COLUMNS].mean()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", default=str(HERE / "runs"))
    runs = Path(ap.parse_args().runs)
    seeds = sorted(p for p in runs.iterdir() if (p / "eval" / "predictions.parquet").exists())
    if not seeds:
        raise SystemExit(f"{runs}: no <seed>/eval/predictions.parquet (run the benchmark first)")
    per_seed = []
    for seed in seeds:
        predictions = pd.read_parquet(seed / "eval" / "predictions.parquet")
        truth = DemoSet.read(seed / "data" / "aligned")
        truth = truth.select(sorted(set(predictions["demo_id"])))
        per_seed.append(seed_anatomy(predictions, truth).groupby("model").mean())
    table = pd.concat(per_seed).groupby(level=0).mean().sort_values("ade_mm")
    print(f"{len(seeds)} seeds ({', '.join(p.name for p in seeds)}), mm")
    print("| model | ADE | path | along-track | cross-track |")
    print("|---|---|---|---|---|")
    for model, r in table.iterrows():
        print(f"| {model} | " + " | ".join(f"{r[c]:.1f}" for c in COLUMNS) + " |")


if __name__ == "__main__":
    main()
