"""How much of an assembly trajectory the initial scene can explain (issue 7): a floor estimate.

    python benchmarks/assembly/scene_noise.py [--dataset ../shared/data/assembly]
        [--manifest n15_v3t3]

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
on the same demos: optimistic). Measured 2026-12-14; since 2026-12-20 every ridge here is the
benchmark ridge's estimator (`reference.ridge_fit`: unpenalised intercept; before, a penalised
constant feature), which moved action_1's LOO ridge from 0.0417 and the test ridge from 0.0263:

| task     | corr(scene, NDQ) | corr(bolt angle, NDQ) | LOO mean | LOO ridge (best λ) |
|----------|------------------|-----------------------|----------|--------------------|
| action_0 | 0.02             | -0.05                 | 0.0194   | 0.0202 (100)       |
| action_1 | -0.02            | 0.76                  | 0.0568   | 0.0427 (1)         |
| action_2 | -0.02            | 0.11                  | 0.0132   | 0.0135 (100)       |
| mean     |                  |                       | 0.0298   | 0.0255 (*)         |

(*) per-task best λ; one λ for all tasks gives at best 0.0275 (λ = 1). The object positions say
nothing about the gripper's orientation; only in action_1 does the bolt's orientation (the
grasp follows it) explain part of it.

On the benchmark's own splits (`--manifest`, default n15_v3t3: K = 15 train, 3 validation and 3
test demos per sub-task and seed), the same two predictors fitted on the train demos, the ridge's
λ chosen per sub-task and seed on the validation NDQ (λ from 0.1 to 1000), scored on the test
demos by the protocol (mean over sub-tasks, then over the 5 seeds), and, for scale, the test
demos' own per-step mean (an oracle: no scene-blind predictor does much better). Measured
2026-12-17 (session 22; this corrects the earlier reading that the bar was out of reach):

| NDQ, mean ± std over seeds | validation | test            |
|----------------------------|------------|-----------------|
| train per-step mean        | 0.0419     | 0.0315 ± 0.0134 |
| ridge, λ chosen on val     | 0.0277     | 0.0264 ± 0.0102 |
| test demos' own mean       |            | 0.0224 ± 0.0072 |

So a per-step linear model that reads the objects' orientations (the bolt's, in action_1) does
reach the 0.026 bar open-loop at K = 15 (0.0264 rounds to it), with λ chosen on validation. The
benchmark's `ridge` / `ridge_select` regressed on positions only (0.031 / 0.032); since they
regress the quaternion on the objects' poses (`orientation_features: poses`) they score 0.022.
Our TP-Transformer's 0.046 then (0.021 since 2026-12-18: README) was worse than the
scene-blind mean: its yaw errors were 1.5-2x the mean's (error_anatomy-style split of the
committed test predictions: 3.8° / 9.2° / 2.5° of yaw against the mean's 2.2° / 7.6° / 1.2°;
tilt is < 1° for every model). The bar is a modelling problem, not a data floor.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from tptraj import io
from tptraj.geometry import ndq, quat_angle, quat_hemisphere_of, quat_normalise, quat_positive_w
from tptraj.models.reference import ridge_fit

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


def aligned_per_step(quats: np.ndarray) -> np.ndarray:
    """quats (N, T, 4) with each step's sign agreeing with the first demo's at that step (a
    per-step regression target; not `quat_align_sequences`, which flips whole sequences)."""
    return quat_hemisphere_of(quats, quats[:1])


def ridge_predict(
    features: np.ndarray, quats: np.ndarray, lam: float, new: np.ndarray
) -> np.ndarray:
    """The benchmark ridge's estimator (`reference.ridge_fit`, unpenalised intercept) of quats
    (N, T, 4), aligned per step, on features (N, F), applied to new features (M, F) ->
    normalised quaternions (M, T, 4)."""
    x_mean, y_mean, w = ridge_fit(features, aligned_per_step(quats).reshape(len(quats), -1), lam)
    return quat_normalise((y_mean + (new - x_mean) @ w).reshape(len(new), *quats.shape[1:]))


def loo_orientation(quats: np.ndarray, features: np.ndarray, lam: float | None) -> float:
    """Leave-one-out NDQ of a per-step predictor of quats (N, T, 4) from features (N, F):
    the per-step mean (lam None) or a ridge regression with penalty lam."""
    quats = aligned_per_step(quats)
    scores = []
    for i in range(len(quats)):
        rest = np.delete(np.arange(len(quats)), i)
        if lam is None:
            pred = quat_normalise(quats[rest].mean(axis=0))
        else:
            pred = ridge_predict(features[rest], quats[rest], lam, features[i : i + 1])[0]
        scores.append(float(ndq(pred, quats[i]).mean()))
    return float(np.mean(scores))


def split_orientation(
    train: tuple[np.ndarray, np.ndarray],
    val: tuple[np.ndarray, np.ndarray],
    test: tuple[np.ndarray, np.ndarray],
    lambdas: tuple[float, ...] = (0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0),
) -> dict[str, float]:
    """NDQ on one split of one sub-task. Each of train / val / test is (features (N, F), quats
    (N, T, 4)). Returns the train per-step mean's NDQ on val and test, the ridge's (λ chosen on
    the val NDQ) on val and test, the chosen λ, and the test demos' own per-step mean on test."""
    (x, q), (xv, qv), (xt, qt) = train, val, test
    mean = quat_normalise(aligned_per_step(q).mean(axis=0))
    on_val = {lam: float(ndq(ridge_predict(x, q, lam, xv), qv).mean()) for lam in lambdas}
    best = min(on_val, key=lambda lam: on_val[lam])
    own = quat_normalise(aligned_per_step(qt).mean(axis=0))
    return {
        "mean_val": float(ndq(mean, qv).mean()),
        "mean_test": float(ndq(mean, qt).mean()),
        "ridge_val": on_val[best],
        "ridge_test": float(ndq(ridge_predict(x, q, best, xt), qt).mean()),
        "lambda": best,
        "own_mean_test": float(ndq(own, qt).mean()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dataset", default="../shared/data/assembly")
    ap.add_argument("--manifest", default="n15_v3t3", help="splits.json manifest (K, seeds)")
    args = ap.parse_args()
    root = Path(args.dataset)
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
        (str(d), str(o)): quat_positive_w(np.array(q, float))
        for d, o, *q in initial[["demo_id", "individual", *QUAT]].itertuples(index=False)
    }
    individuals = sorted(initial["individual"].astype(str).unique())
    by_demo = {str(k): g[["x", "y", "z", *QUAT]].to_numpy() for k, g in traj.groupby("demo_id")}
    print("| task | demos | closest pair (scene mm) | fit at 0 | floor | corr |")
    orientation_rows = []
    features_of: dict[str, np.ndarray] = {}
    quats_of: dict[str, np.ndarray] = {}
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
                )
                for d in rows["demo_id"]
            ]
        )  # positions in dm, so one λ suits both kinds of feature
        features_of.update(zip(rows["demo_id"], features, strict=True))
        quats_of.update(zip(rows["demo_id"], poses[..., 3:], strict=True))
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
    splits = io.read_json(root / "splits.json")["files"][args.manifest]["splits"]
    per_seed: dict[str, list[dict[str, float]]] = {}
    for task, by_seed in sorted(splits.items()):
        for seed, roles in sorted(by_seed.items()):

            def role(name: str, task: str = task, roles: dict = roles) -> tuple:
                ids = [f"{task}/{r}" for r in roles[name]]
                return np.stack([features_of[d] for d in ids]), np.stack([quats_of[d] for d in ids])

            scores = split_orientation(role("train"), role("valid"), role("test"))
            per_seed.setdefault(seed, []).append(scores)
            print(
                f"{args.manifest} {seed} {task}: "
                + json.dumps({k: round(v, 4) for k, v in scores.items()})
            )
    seed_means = {
        k: [np.mean([t[k] for t in tasks]) for tasks in per_seed.values()]
        for k in ("mean_val", "mean_test", "ridge_val", "ridge_test", "own_mean_test")
    }
    print(f"\n| NDQ on {args.manifest}, mean (± std) over {len(per_seed)} seeds | value |")
    for k, v in seed_means.items():
        print(f"| {k} | {np.mean(v):.4f} ± {np.std(v, ddof=1):.4f} |")


if __name__ == "__main__":
    main()
