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

Orientation (the NDQ bar, 0.026) is another matter. Per sub-task, the correlation between the
scene distance and the gripper's per-step NDQ between two demos, and leave-one-out NDQ with
*all other* demos of the sub-task as training data (20–28 demos, more than K = 15): the
per-step mean quaternion, and a per-step linear (ridge) regression of the quaternion on every
object's initial position and quaternion (sign-fixed, qw ≥ 0), best of λ = 1, 10, 100 (chosen
on the same demos: optimistic). Measured 2026-12-14:

| task     | corr(scene, NDQ) | corr(bolt angle, NDQ) | LOO mean | LOO ridge (best λ) |
|----------|------------------|-----------------------|----------|--------------------|
| action_0 | 0.02             | -0.05                 | 0.0194   | 0.0202 (100)       |
| action_1 | -0.02            | 0.76                  | 0.0568   | 0.0417 (1)         |
| action_2 | -0.02            | 0.11                  | 0.0132   | 0.0135 (100)       |
| mean     |                  |                       | 0.0298   | 0.0251 (*)          |

(*) per-task best λ; one λ for all tasks gives at best 0.0271 (λ = 1). The object positions say
nothing about the gripper's orientation; only in action_1 does the bolt's orientation (the
grasp follows it) explain part of it. Even with more demos than the benchmark's 15 and λ
picked on the evaluated demos themselves, a linear model lands at 0.025–0.027, at the bar and
not clearly under it; the per-step mean, 0.030, is what the scene-blind part costs. The
published 0.026 comes from re-anchoring on the true gripper pose mid-trajectory, which an
open-loop model cannot do.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from tptraj.geometry import ndq, quat_angle, quat_normalise

# the objects each sub-task moves or places onto (the bin of action_1 is unreliable upstream)
QUAT = ["qx", "qy", "qz", "qw"]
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


def sign_fixed(q: np.ndarray) -> np.ndarray:
    """Quaternions (..., 4) with qw ≥ 0, so that q and −q give the same regression features."""
    return np.where(q[..., 3:] < 0, -q, q)


def loo_orientation(quats: np.ndarray, features: np.ndarray, lam: float | None) -> float:
    """Leave-one-out NDQ of a per-step predictor of quats (N, T, 4) from features (N, F):
    the per-step mean (lam None) or a ridge regression with penalty lam."""
    quats = np.where(np.sum(quats * quats[:1], axis=-1, keepdims=True) < 0, -quats, quats)
    scores = []
    for i in range(len(quats)):
        rest = np.delete(np.arange(len(quats)), i)
        if lam is None:
            pred = quat_normalise(quats[rest].mean(axis=0))
        else:
            a, y = features[rest], quats[rest].reshape(len(rest), -1)
            w = np.linalg.solve(a.T @ a + lam * np.eye(a.shape[1]), a.T @ y)
            pred = quat_normalise((features[i] @ w).reshape(quats.shape[1:]))
        scores.append(float(ndq(pred, quats[i]).mean()))
    return float(np.mean(scores))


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
    quat = {
        (str(d), str(o)): sign_fixed(np.array(q, float))
        for d, o, *q in initial[["demo_id", "individual", *QUAT]].itertuples(index=False)
    }
    individuals = sorted(initial["individual"].astype(str).unique())
    by_demo = {str(k): g[["x", "y", "z", *QUAT]].to_numpy() for k, g in traj.groupby("demo_id")}
    print("| task | demos | closest pair (scene mm) | fit at 0 | floor | corr |")
    orientation_rows = []
    for task, rows in demos.groupby("task"):
        length = int(rows["upstream_padded_len"].iloc[0])
        paths, scenes = [], []
        for demo in rows["demo_id"]:
            p = by_demo[demo][:length]
            paths.append(np.vstack([p, np.repeat(p[-1:], length - len(p), axis=0)]))
            scenes.append([xyz[(demo, o)] for o in HANDLED[str(task)]])
        poses = np.stack(paths)  # (N, T, 7)
        scene, dist = pair_distances(poses[..., :3], np.asarray(scenes))
        near = np.argsort(scene)[: max(10, len(scene) // 3)]
        _, at_zero = np.polyfit(scene[near], dist[near], 1)
        print(
            f"| {task} | {len(rows)} | {scene.min():.1f} | {at_zero:.1f} | "
            f"{at_zero / np.sqrt(2):.1f} mm | {np.corrcoef(scene, dist)[0, 1]:.2f} |"
        )
        i, j = np.triu_indices(len(poses), 1)
        pair_ndq = ndq(poses[i, :, 3:], poses[j, :, 3:]).mean(axis=1)
        bolt = np.stack([quat[(d, "bolt1")] for d in rows["demo_id"]])
        features = np.stack(
            [
                np.concatenate(
                    [np.concatenate([xyz[(d, o)] / 100.0, quat[(d, o)]]) for o in individuals]
                    + [np.ones(1)]
                )
                for d in rows["demo_id"]
            ]
        )  # positions in dm, so one λ suits both kinds of feature
        ridge = {lam: loo_orientation(poses[..., 3:], features, lam) for lam in (1.0, 10.0, 100.0)}
        best = min(ridge, key=lambda lam: ridge[lam])
        orientation_rows.append(
            f"| {task} | {np.corrcoef(scene, pair_ndq)[0, 1]:.2f} | "
            f"{np.corrcoef(quat_angle(bolt[i], bolt[j]), pair_ndq)[0, 1]:.2f} | "
            f"{loo_orientation(poses[..., 3:], features, None):.4f} | "
            f"{ridge[best]:.4f} ({best:g}) |"
        )
    print("\n| task | corr(scene, NDQ) | corr(bolt angle, NDQ) | LOO mean | LOO ridge (best λ) |")
    print("\n".join(orientation_rows))


if __name__ == "__main__":
    main()
