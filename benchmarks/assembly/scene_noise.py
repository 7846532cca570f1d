"""How much of an assembly trajectory the initial scene can explain (issue 7): a floor estimate.

    python benchmarks/assembly/scene_noise.py [--dataset ../shared/data/assembly]

For every pair of demos of a sub-task it measures the scene distance (the largest
displacement, in mm, of the objects that the sub-task handles: nut + jig, bolt + jig,
jig + bin; ZED poses) and the trajectory distance (per-step ADE between the two demos,
padded as upstream pads). Two demos of the *same* scene would differ only by the
demonstrator's variability ε, and E‖ε₁ − ε₂‖ ≈ √2 E‖ε‖ for independent isotropic noise, so a
line fitted through the nearest third of the pairs, extrapolated to scene distance 0 and
divided by √2, estimates the ADE of a perfect predictor of the mean trajectory given the
scene. It is an extrapolation (no two demos share a scene), so read it as an order of
magnitude, not a bound.

Measured 2026-12-14 on all 73 demos:

| task     | demos | closest pair (scene mm) | fit at 0 | floor ≈ | corr(scene, traj) |
|----------|-------|-------------------------|----------|---------|-------------------|
| action_0 | 29    | 16.6                    | 10.6     | 7.5 mm  | 1.00              |
| action_1 | 23    | 16.8                    | 7.9      | 5.6 mm  | 0.99              |
| action_2 | 21    | 0.9                     | 7.9      | 5.6 mm  | 0.96              |

So the scene explains nearly all of the trajectory differences, and the open-loop error of
our best models at K = 15 (≈ 14 mm) is mostly the cost of learning the scene's effect from 15
demos, not demonstrator noise: the 12 mm bar is not ruled out by the data.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

# the objects each sub-task moves or places onto (the bin of action_1 is unreliable upstream)
HANDLED = {
    "action_0": ["nut1", "jig1"],
    "action_1": ["bolt1", "jig1"],
    "action_2": ["jig1", "bin1"],
}


def pair_distances(trajectories: np.ndarray, scenes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """trajectories (N, T, 3), scenes (N, O, 3) -> per pair (scene distance, trajectory ADE)."""
    i, j = np.triu_indices(len(trajectories), 1)
    traj = np.linalg.norm(trajectories[i] - trajectories[j], axis=-1).mean(axis=1)
    scene = np.linalg.norm(scenes[i] - scenes[j], axis=-1).max(axis=1)
    return scene, traj


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dataset", default="../shared/data/assembly")
    root = Path(ap.parse_args().dataset)
    if not (root / "demos.parquet").exists():
        raise SystemExit(f"{root}/demos.parquet: not found (pass --dataset)")
    demos = pd.read_parquet(root / "demos.parquet")
    traj = pd.read_parquet(root / "trajectories.parquet").sort_values(["demo_id", "step"])
    objects = pd.read_parquet(root / "objects.parquet")
    initial = objects[objects["is_initial"]]
    xyz = {
        (str(d), str(o)): np.array([x, y, z])
        for d, o, x, y, z in initial[["demo_id", "individual", "x", "y", "z"]].itertuples(
            index=False
        )
    }
    by_demo = {str(k): g[["x", "y", "z"]].to_numpy() for k, g in traj.groupby("demo_id")}
    print("| task | demos | closest pair (scene mm) | fit at 0 | floor | corr |")
    for task, rows in demos.groupby("task"):
        length = int(rows["upstream_padded_len"].iloc[0])
        paths, scenes = [], []
        for demo in rows["demo_id"]:
            p = by_demo[demo][:length]
            paths.append(np.vstack([p, np.repeat(p[-1:], length - len(p), axis=0)]))
            scenes.append([xyz[(demo, o)] for o in HANDLED[str(task)]])
        scene, dist = pair_distances(np.stack(paths), np.asarray(scenes))
        near = np.argsort(scene)[: max(10, len(scene) // 3)]
        _, at_zero = np.polyfit(scene[near], dist[near], 1)
        print(
            f"| {task} | {len(rows)} | {scene.min():.1f} | {at_zero:.1f} | "
            f"{at_zero / np.sqrt(2):.1f} mm | {np.corrcoef(scene, dist)[0, 1]:.2f} |"
        )


if __name__ == "__main__":
    main()
