"""Classical baselines: fit time per task against the issue's goals, and a test scoreboard.

    python -m benchmarks.baselines [--aligned data/aligned] [--truth data/truth] [--seed 0]

Data: the pipeline's DTW-aligned demos (`--aligned`, splits as assigned by `filter`) when they
exist; otherwise the simulator's ground truth (`--truth`, faulty demos left out), each demo
resampled to its task's median length at uniform *true* phase (warp.parquet), i.e. an oracle
time alignment, split 60/20/20 with `--seed`. Positions are normalised on the train split.

Goals (issue 6, per task on 2 cores): TP-GMM ≤ 0.2 s, KMP ≤ 0.5 s, TP-ProMP ≤ 0.5 s. Ratios are
printed against the goals and against the mean baseline's fit time measured in the same run.
OpenBLAS runs single-threaded (set before numpy loads): on the small matrices here extra
threads only contend. Results: reports/benchmark_baselines.json.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from tptraj import io
from tptraj.data import DemoSet, trajectories_frame
from tptraj.geometry import quat_continuous, quat_normalise
from tptraj.metrics import evaluate_models, scoreboard
from tptraj.models.protocol import TrajectoryModel, get_model_class
from tptraj.prep.normalise import fit_stats

MODELS = ["mean", "ridge", "frame_mean", "tpgmm", "kmp", "tppromp"]
GOALS_S = {"tpgmm": 0.2, "kmp": 0.5, "tppromp": 0.5}


def from_truth(truth: Path, seed: int) -> DemoSet:
    """Oracle-aligned world DemoSet from the simulator's truth files (see module doc)."""
    demos = pd.read_parquet(truth / "demos.parquet")
    demos = demos[~demos["faulty"]]
    objects = pd.read_parquet(truth / "objects.parquet")
    traj = pd.read_parquet(truth / "trajectories.parquet")
    warp = pd.read_parquet(truth / "warp.parquet")
    rng = np.random.default_rng(seed)
    index, poses_by_demo = [], {}
    for task, group in demos.groupby("task"):
        steps = int(group["n_frames"].median())
        ids = list(group["demo_id"])
        order = rng.permutation(len(ids))
        n_train, n_val = int(0.6 * len(ids)), int(0.2 * len(ids))
        for rank, i in enumerate(order):
            demo = ids[i]
            tr = traj[traj["demo_id"] == demo].sort_values("step")
            phase = warp[warp["demo_id"] == demo].sort_values("frame")["phase"].to_numpy()
            target = np.linspace(phase[0], phase[-1], steps)
            src = tr[["x", "y", "z", "qx", "qy", "qz", "qw"]].to_numpy(np.float64).copy()
            src[:, 3:] = quat_continuous(src[:, 3:])
            out = np.stack([np.interp(target, phase, src[:, c]) for c in range(7)], axis=1)
            out[:, 3:] = quat_normalise(out[:, 3:])
            poses_by_demo[demo] = out
            split = "train" if rank < n_train else "val" if rank < n_train + n_val else "test"
            index.append(
                {
                    "demo_id": demo,
                    "task": task,
                    "n_steps": steps,
                    "split": split,
                    "source": "simulate",
                    "source_demo": demo,
                    "has_orientation": True,
                }
            )
    idx = pd.DataFrame(index)
    scenes = (
        objects[objects["demo_id"].isin(idx["demo_id"])]
        .drop(columns=["first_moving_frame"])
        .assign(has_orientation=True, fit_rms_mm=0.0, n_markers=0, n_frames=0)
    )
    trajectories = pd.concat(
        [trajectories_frame([d], poses_by_demo[d][None], 12.5) for d in idx["demo_id"]],
        ignore_index=True,
    )
    return DemoSet(idx, scenes.reset_index(drop=True), trajectories)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--aligned", default="data/aligned")
    parser.add_argument("--truth", default="data/truth")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="reports/benchmark_baselines.json")
    args = parser.parse_args()
    if (Path(args.aligned) / "index.parquet").exists():
        world, source = DemoSet.read(args.aligned), f"{args.aligned} (DTW-aligned)"
    else:
        world, source = from_truth(Path(args.truth), args.seed), f"{args.truth} (oracle phase)"
    train_w = world.split("train")
    assert train_w.trajectories is not None
    stats = fit_stats(train_w.trajectories)
    train, val = train_w.to_normalised(stats), world.split("val").to_normalised(stats)
    test = world.split("test")
    print(
        f"data: {source}; {len(train)} train / {len(val)} val / {len(test)} test demos, "
        f"tasks {world.tasks}"
    )

    for name in MODELS:  # import every model module before any clock starts
        get_model_class(name)
    models: dict[str, TrajectoryModel] = {}
    times: dict[str, dict[str, Any]] = {}
    for name in MODELS:
        start = time.perf_counter()
        models[name] = get_model_class(name)().fit(train, val, np.random.default_rng(args.seed))
        per_task = dict(getattr(models[name], "fit_seconds_", {}))
        times[name] = {"total": time.perf_counter() - start, "tasks": per_task}
    _, metrics = evaluate_models(models, test.to_normalised(stats), test, times)
    print(scoreboard(metrics))

    ref = times["mean"]["tasks"]
    print("\nfit s per task (ratio to the goal | to the mean baseline in this run)")
    speed: dict[str, Any] = {}
    for name in MODELS:
        cells = []
        for task, s in times[name]["tasks"].items():
            goal = GOALS_S.get(name)
            speed.setdefault(name, {})[task] = {
                "fit_s": s,
                "goal_s": goal,
                "vs_mean": s / ref[task],
            }
            g = "" if goal is None else f" {s / goal:.2f}× goal"
            cells.append(f"{task} {s:.3f}s{g} | {s / ref[task]:.1f}× mean")
        print(f"  {name:<11}" + "; ".join(cells))
    io.write_json(
        {
            "source": source,
            "metrics": metrics,
            "fit": speed,
            "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
        },
        args.out,
    )
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
