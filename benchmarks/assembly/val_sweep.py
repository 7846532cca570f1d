"""Validation-only experiments for the assembly benchmark's TP-Transformer (issue 7).

    python benchmarks/assembly/val_sweep.py NAME SEEDS [key=value ...]

e.g. `... offset 9871,9872,9873 output=offset_from_mean aug.angle_max_deg=360`. Keys are
fields of the `models.tp_transformer` entry, or of `augment` with an `aug.` prefix, or
`import.position_only_types=[bolt, nut]` (what `import_poses.assembly.position_only_types`
does: those types' orientations become unknown), or `import.drop_objects=[action_0/bin1]`
(those `<task>/<individual>` objects leave the scenes, on top of the import's own
`drop_objects`; the normalisation does not use scenes), or `import.start_token=true` (the
gripper's step-0 pose, known before the robot moves, as one more scene object), or
`jitter.scale=0.5` (`ridge_jittered`: each copy's scene is first jittered as the data's scenes
vary and its path moved by the ridge's answer, then rotated), or `shift.mm=30` (`shifted`: each
rotated copy also moved by a horizontal offset ~ N(0, 30² mm²)); values are YAML. Run from the
project root after `dvc repro benchmarks/assembly/dvc.yaml` (it reads each seed's
runs/<seed>/data/normalised and re-augments the train split itself). It trains
on the train split, scores the validation demos only (the test demos are never read), prints
one JSON line per seed and appends a summary line to --log.

`--members M` trains M models (training seeds 0..M-1) per data seed and scores their mean
prediction. The log holds the runs of this script below, one JSON line per experiment,
up to the ensemble row; the later rows (2026-12-14) come from runs stopped once their first
seeds had answered and from one-off scripts (per-sub-task models, the ridge average), and
are quoted in that session's closing note.

Measured 2026-12-13/14 (manifest n15_v3t3, 40 epochs, 2 cores, ~150 s per seed and member
(d_model 64; ~220 s at 128);
validation ADE in mm, mean over the three sub-tasks, then over the seeds; NDQ of the
predictions, except the first session's rows, whose NDQ is the best epoch's):

| variant (offset_from_mean unless said)          | 9871  | 9872  | 9873  | mean   | val NDQ |
|-------------------------------------------------|-------|-------|-------|--------|---------|
| output: pose, ±30° (DVCLive of the earlier run) |       |       |       | 16.29  | 0.060   |
| ±30°, random pivot (the earlier choice)         | 15.12 | 14.96 | 12.91 | 14.33  | 0.056   |
| **±45°, random pivot (chosen)**                 | 14.62 | 14.47 | 12.56 | **13.88** | 0.055 |
| ±10° / ±15° / ±60°                              | 18.32 / 17.08 / 15.42 | | |  |         |
| 0-360°                                          | 18.29 | 15.64 | 16.99 | 16.97  | 0.082   |
| ±30°, pivot: start                              | 18.09 |       |       |        | 0.062   |
| ±30°, no augmentation, 440 epochs               | 22.71 |       |       |        | 0.053   |
| ±30°, gripper_orientation: keep                 | 15.79 |       |       |        | 0.052   |
| ±30°, 80 epochs                                 | 14.89 |       |       |        | 0.045   |
| ±30°, dropout 0                                 | 15.93 |       |       |        | 0.057   |
| ±30°, 20 copies, 20 epochs (same compute)       | 16.31 |       |       |        | 0.057   |
| ±30°, ensemble of 3 training seeds              | 14.69 |       |       |        | 0.061   |
| ±45°, orientation_weight 3                      | 16.13 | 15.21 |       |        | 0.044   |
| ±45°, one model per sub-task (same compute)     | 18.22 |       |       |        | 0.075   |
| ±45°, offset_from_ridge, in-sample prior ¹      | 16.31 | 12.07 | 13.02 | 13.80  | 0.044   |
| ±45°, offset_from_ridge, leave-one-out prior ¹  | 16.17 |       |       |        | 0.047   |
| ridge baseline alone (for the two rows above)   | 16.15 | 12.44 | 13.06 | 13.88  | 0.044   |
| mean of the ±45° model and ridge (not a model)  | 14.02 | 12.01 | 11.97 | 12.67  | 0.049   |
| ±45°, weight_decay 0.05 (AdamW)                 | 14.83 | 14.43 | 12.40 | 13.89  | 0.056   |
| ±45°, d_model 32, d_ff 128                      | 18.33 |       |       |        | 0.070   |
| ±45°, lr 1e-3                                   | 16.55 |       |       |        | 0.068   |
| **±45°, d_model 128, d_ff 512 (chosen)**        | 13.96 | 13.90 | 12.32 | **13.39** | 0.055 |
| d128: bolt and nut orientations hidden          | 14.53 |       |       |        | 0.059   |
| d128: object_pointer position head ²            | 15.01 |       |       |        | 0.041   |
| d128: exponential moving average of weights ³   | 14.13 |       |       |        | 0.054   |
| d_model 192, d_ff 768                           | 15.19 |       |       |        | 0.044   |
| d128: dropout 0.2                               | 15.18 |       |       |        | 0.063   |
| d128: gripper_orientation: keep                 | 14.80 |       |       |        | 0.053   |
| d128: test-time rotations, ±20°, 5 angles ⁴     | 13.84 |       |       |        | 0.052   |
| d128, training seed 1 ⁵                         | 14.17 | 14.36 | 12.66 | 13.73  | 0.050   |
| d128, training seed 2 ⁵                         | 13.48 | 14.27 | 13.07 | 13.61  | 0.055   |
| d128: ensemble of training seeds 0, 1, 2 ⁵      | 13.32 | 13.20 | 12.20 | 12.91  | 0.050   |
| d128 ensemble of 3 and ridge, averaged ⁵        | 13.50 | 11.65 | 11.87 | 12.34  | 0.046   |
| d128 (seed 0) and ridge, averaged ⁵             | 13.83 | 11.97 | 11.85 | 12.55  | 0.048   |
| d128: lr 4e-3 (2e-3 kept)                       | 15.50 |       |       |        | 0.053   |
| d128: decoder_stride 2 (2.2x faster training)   | 14.10 | 14.05 | 12.62 | 13.59  | 0.051   |
| d128: decoder_stride 2, ensemble of 3 ⁶          | 13.56 | 13.75 | 12.38 | 13.23  | 0.046   |
| d128: decoder_stride 2, 80 epochs (best: 35th)  | 15.00 |       |       |        | 0.060   |
| d128: aug.mix_fraction 0.5 (branch `exp/mix`) ⁷  | 14.48 | 14.36 |       |        | 0.058   |
| d128: orientation_loss: separate                | 13.93 | 14.67 | 12.30 | 13.63  | 0.046   |
| d128: orientation_loss: separate, weight 2      | 15.15 |       |       |        | 0.046   |
| d128: linear_skip (branch `exp/linear-skip`) ⁸   | 16.16 |       |       |        | 0.059   |
| d128: orientation = the per-step mean ⁹         | 15.18 |       |       |        | 0.062   |
| d128: scene noise, 5 mm per axis ¹⁰              | 14.21 |       |       |        | 0.060   |
| d128: action_0 sees only the nut and the jig ¹¹  | 14.62 | 14.05 |       |        | 0.057   |
| d128: mean prior in the jig's heading frame ¹²   | 19.37 | 16.34 |       |        | 0.049   |
| d128: recorded demos weighted 5× their copies ¹³ | 14.95 | 13.40 | 12.71 | 13.69  | 0.057   |
| d128: object_rotation: matrix                   | 13.89 | 13.90 | 13.82 | 13.87  | 0.042   |
| d128: matrix and orientation_loss: separate     | 15.16 | 13.37 | 14.54 | 14.36  | 0.041   |
| d128: 3 + 3 layers (1.2x the training)         | 14.22 | 13.33 | 12.58 | 13.37  | 0.049   |
| *from here on: an AMD EPYC without AVX-512* ¹⁴  |       |       |       |        |         |
| d128 (chosen), rerun on that machine            | 14.21 | 13.59 | 12.49 | 13.43  | 0.057   |
| d128: batch_size 16 (2x the optimizer steps)    | 14.67 | 13.05 | 13.36 | 13.69  | 0.049   |
| d128: 8 heads (1.45x the training)              | 13.73 | 13.85 | 12.58 | 13.38  | 0.049   |
| d128 (chosen), dropout masks 15 bits a draw ¹⁵   | 14.03 | 13.82 | 13.16 | 13.67  | 0.052   |
| d128: gripper start pose as a scene token ¹⁶    | 14.84 | 13.68 | 12.85 | 13.79  | 0.051   |
| d128: 14 copies (1.4x the training) ¹⁷          | 15.46 | 14.22 | 12.97 | 14.22  | 0.049   |
| d128: ridge-consistent scene jitter, scale 0.25 ¹⁸ | 13.99 | 13.85 | 12.28 | 13.37 | 0.054 |
| d128: ridge-consistent scene jitter, scale 0.5 ¹⁸ | 13.85 | 13.38 | 13.12 | 13.45  | 0.055   |
| d128: ridge-consistent scene jitter, scale 1 ¹⁸  | 14.50 | 13.42 | 13.54 | 13.82  | 0.059   |
| d128: copies also shifted, σ 30 mm per axis ¹⁹   | 14.76 | 14.32 | 12.72 | 13.93  | 0.051   |
| d128: decoder tokens carry the mean pose ²⁰       | 14.69 | 13.60 | 12.95 | 13.74  | 0.051   |

¹ branch `exp/offset-from-ridge` (not on main): the transformer learns the residual of a
per-task ridge prior; with the leave-one-out prior (whose residuals on the training demos are
as large as on new ones) the best epoch is the first — the network adds nothing to the linear
model, while on its own it beats ridge on action_0 (13.9 against 21.5 mm on seed 9871). The
plain average of the two independent models is 1.2 mm better than either: their errors differ.
² branch `exp/object-pointer`: every step attends over the objects and is anchored at a
learned convex combination of their positions and the mean pose; the head adds an offset.
³ branch `exp/ema`: `ema_decay: 0.99`, the average is validated and kept; the cosine schedule
already ends at a low rate, so the average is close to the last weights.
⁴ a one-off probe (not this script): the same trained model, its validation scenes turned by
−20…20° about the vertical through the objects' centroid, the predictions turned back and
averaged (±10°: 13.89; ±30°: 13.95; ±45°: 14.49; pivot at the predicted path's centroid:
13.80): the augmented model is already close to rotation-equivariant there.
⁵ a one-off script (the same members as `--members 3`, their predictions kept): the
ensemble gains 0.5 mm on the chosen single model (seed 0) for 3x the training; even averaged
with ridge (not a model), the validation score stays above 12 mm.
⁶ `--members 3` (members differ in their training seed only, as in the
`tp_transformer_ensemble` model): 1.3x the single stride-1 model's training for −0.16 mm;
at stride 1 an ensemble of 3 gains 0.48 mm for 3x. On the test demos (one-off benchmark run
with this ensemble added, 5 seeds) it scored 13.85 ± 1.56 mm, NDQ 0.044, against the single
model's 13.41 ± 1.06, 0.050: the validation gain was noise.
⁷ half of the copies are first mixed with another train demo of the same sub-task (positions
lerped, quaternions slerped, one weight uniform in [0, 1)) and then rotated: worse on both
seeds, so not merged.
⁸ a per-task, per-step, per-object-type linear map of each object's pose token, added to the
output and trained jointly (ridge inside the network): action_0 goes to 19.0 mm from 12.2,
near ridge's 21.5; the network turns ridge-like instead of combining the two.
⁹ branch `exp/orientation-mean`: the network predicts positions only (positions-only loss)
and the orientation is the training demos' per-step mean: worse on both counts on validation,
although the mean's test NDQ (0.032) is better than the network's (0.050): with 3 validation
demos per sub-task, NDQ differences between seeds are large. Learning the orientation also
helps the positions.
¹⁰ branch `exp/frame-prior` (`scene_noise_mm: 5`): fresh Gaussian noise on every object
position token at each training step, as camera noise would be.
¹¹ `import.drop_objects=[action_0/bin1, action_0/bolt1]`: action_0 handles only the nut and
the jig (dataset README), and a ridge on the nut alone beats one on every object there (13.1
against 17.2 mm on seeds 9871-9873), but the transformer gets worse on action_0 itself
(13.6 / 15.8 against 12.2 / 15.0 mm).
¹² branch `exp/frame-prior` (`output: offset_from_frame_mean, prior_frame: jig`): the
per-step mean taken in the jig's heading frame (the jig is fixed in the recordings, to
0.3 mm and 0.27° of yaw), so a rotated copy gets a rotated prior and the network only
the residual. The prior alone is right (it scores the same on copies as on their originals),
yet the trained network is much worse: the large rigid offsets of the copies seem to be
what teaches the network where things are.
¹³ branch `exp/original-weight` (`original_weight: 5`): the recorded train demos weigh 5×
each copy in the loss (half of the weight with 10 copies).
¹⁴ torch picks its CPU kernels at run time, and the training turns their rounding
differences into a few tenths of a mm (the chosen configuration: 13.43 against 13.39 on the
earlier machine, from byte-identical data; on the test demos 13.64 against 13.41 mm). Compare
rows measured on the same machine only. ~300 s of training per seed there (~220 s before).
¹⁵ `modeling.dropout` (commit 0cf0160, on main): the same dropout distribution with masks cut
from one 64-bit draw per 4 entries instead of torch's per-entry `bernoulli_`, so the random
stream, and with it every trained network, differs. Training takes ~210 s per seed instead of
~300 s on that machine; the +0.24 mm is within what training seeds do (13.39 / 13.73 / 13.61).
Rows above were measured with torch's dropout.
¹⁶ `import.start_token=true`: the gripper's step-0 pose (which the robot knows before it moves;
constant in the recordings, turned with each rotated copy) as one more scene object, of type
"gripper_start", so the network sees where a copy's trajectory starts: equal within noise.
¹⁷ `aug.copies=14` at 40 epochs: what the faster dropout's saving would buy in more distinct
rotated copies. Worse on two seeds, whose best epochs come earlier (32 and 28 of 40): more
optimizer steps overfit here, as 80 epochs did.
¹⁸ `jitter.scale=C` (`ridge_jittered`, 2026-12-14): before its rotation, each copy's objects
move by δ ~ N(0, C² Σ) (Σ: the covariance of the sub-task's train scenes, so the fixed jig
stays put) and its path by δ·W, the sub-task's per-step ridge (λ chosen on validation): new
scenes beyond rigid turns, with the linear model's answer as their paths, since averaging
the network with ridge had helped. Scale 0.5 and 1 ran in a prototype script that builds
frame-equal training sets (checked on seed 9871). On seeds 9874 / 9875 the chosen
configuration scores 12.72 / 13.68 and scale 0.5 12.68 / 14.19, so over all five seeds
13.48 against 13.44: a tie, not adopted.
¹⁹ `shift.mm=30` (`shifted`, 2026-12-14): each rotated copy, scene and path together, also
moved by one horizontal offset ~ N(0, σ² I₂): translations beyond what the random pivots
give. Worse on two seeds of three (+0.26 mm on the mean): not adopted.
²⁰ branch `exp/query-prior` (`query_pose: mean`): each decoder token's pose slot holds the
per-task, per-step mean pose (the `offset_from_mean` prior) instead of zeros, so the
cross-attention can weigh the objects by where the gripper usually is at that step: a tie.

The noise floor: on seed 9871 the three training seeds of the ±30° variant alone give 15.12,
16.20 and 14.42 mm, so single-seed differences under ~1 mm mean nothing; ±45° was adopted
because it beat ±30° on each of the three data seeds (by 0.50, 0.49, 0.35 mm). The ensemble
of three gains 0.56 mm on its members' mean for 3x the training: not worth it here.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch
import yaml

from schemas.params.prep import AugmentParams
from schemas.params.transformer import TransformerParams
from tptraj import io
from tptraj.data import DemoSet
from tptraj.geometry import axis_vector, ndq
from tptraj.importers import scenes_frame
from tptraj.models.ensemble import ensemble_mean
from tptraj.models.reference import RidgeBaseline, object_features
from tptraj.models.transformer import TPTransformer
from tptraj.prep.augment import augment_demos
from tptraj.prep.normalise import NormStats

HERE = Path(__file__).resolve().parent
XYZ, QUAT = ["x", "y", "z"], ["qx", "qy", "qz", "qw"]


def without_orientation(demos: DemoSet, object_types: list[str]) -> DemoSet:
    """`demos` with the orientation of every object of `object_types` unknown (identity)."""
    scenes = demos.scenes.copy()
    hidden = scenes["object_type"].isin(object_types).to_numpy()
    scenes.loc[hidden, "has_orientation"] = False
    scenes.loc[hidden, QUAT] = (0.0, 0.0, 0.0, 1.0)
    return replace(demos, scenes=scenes)


def without_objects(demos: DemoSet, drop: list[str]) -> DemoSet:
    """`demos` without the objects named "<task>/<individual>" in `drop` (what
    `import_poses.assembly.drop_objects` does before normalisation, which does not use them)."""
    if not drop:
        return demos
    scenes = demos.scenes.merge(demos.index[["demo_id", "task"]], on="demo_id", how="left")
    names = scenes["task"].astype(str) + "/" + scenes["individual"].astype(str)
    return replace(demos, scenes=demos.scenes[~names.isin(drop).to_numpy()].reset_index(drop=True))


def with_start_token(demos: DemoSet) -> DemoSet:
    """`demos` with the gripper's initial pose (its trajectory's step 0, which a robot knows
    before it moves) as one more scene object of type "gripper_start"; added before the
    augmentation, so a rotated copy's token turns with its trajectory."""
    assert demos.trajectories is not None
    start = demos.trajectories[demos.trajectories["step"] == 0]
    n = len(start)
    rows = scenes_frame(
        start["demo_id"].to_numpy(),
        np.full(n, "gripper_start", dtype=object),
        np.full(n, "gripper_start", dtype=object),
        start[XYZ].to_numpy(),
        start[QUAT].to_numpy(),
        np.ones(n, dtype=bool),
    )
    scenes = pd.concat([demos.scenes, rows.astype(demos.scenes.dtypes.to_dict())])
    scenes = scenes.sort_values("demo_id", kind="stable").reset_index(drop=True)
    return replace(demos, scenes=scenes)


def ridge_jittered(
    demos: DemoSet, aug: AugmentParams, up_axis: str, rng: np.random.Generator, scale: float
) -> DemoSet:
    """The train split plus `aug.copies` copies per train demo, each first jittered and then
    rotated as `augment_demos` rotates: the objects of its sub-task move by
    δ ~ N(0, scale² Σ) (Σ: the covariance of the train demos' object positions, drawn as a
    random combination of their deviations, so objects that never move stay put) and the
    trajectory by δ·W, the position part of the sub-task's per-step ridge (the `ridge`
    baseline, λ chosen on the validation demos): copies whose scene changes as the data's
    scenes do, and whose path follows the linear model's answer to that change."""
    train, val = demos.split("train"), demos.split("val")
    assert train.trajectories is not None
    ridge = RidgeBaseline().fit(train, val, np.random.default_rng(0))
    trajs = {str(k): v.sort_values("step") for k, v in train.trajectories.groupby("demo_id")}
    scenes = {str(k): v for k, v in train.scenes.groupby("demo_id")}
    index_rows: list[dict[Any, Any]] = []
    scene_parts, traj_parts = [], []
    for task in train.tasks:
        sub, state = train.task(task), ridge.tasks_[task]
        features = object_features(sub, state.objects)  # (N, 3·objects)
        deviations = features - features.mean(axis=0)
        dim = 7 if state.has_orientation else 3
        w = state.weights.reshape(features.shape[1], state.n_steps, dim)[..., :3]  # (P, T, 3)
        for row in sub.index.to_dict("records"):
            demo_id = str(row["demo_id"])
            for k in range(aug.copies):
                weights = rng.standard_normal(len(sub)) * scale / np.sqrt(len(sub) - 1)
                delta = weights @ deviations  # (P,)
                name = f"{demo_id}~j{k}"
                scene = scenes[demo_id].assign(demo_id=name)
                for o, individual in enumerate(state.objects):
                    at_object = (scene["individual"] == individual).to_numpy()
                    scene.loc[at_object, XYZ] = (
                        scene.loc[at_object, XYZ].to_numpy() + delta[3 * o : 3 * o + 3]
                    )
                traj = trajs[demo_id].assign(demo_id=name)
                shift = np.einsum("p,ptc->tc", delta, w)[: len(traj)]  # (T, 3)
                traj[XYZ] = traj[XYZ].to_numpy() + shift
                index_rows.append({**row, "demo_id": name})
                scene_parts.append(scene)
                traj_parts.append(traj)
    moved = replace(
        train,
        index=pd.DataFrame(index_rows).astype(train.index.dtypes.to_dict()),
        scenes=pd.concat(scene_parts, ignore_index=True),
        trajectories=pd.concat(traj_parts, ignore_index=True),
    )
    rotated = augment_demos(moved, aug.model_copy(update={"copies": 1}), up_axis, rng)
    copies = rotated.select(list(rotated.index["demo_id"][rotated.index["source"] == "augment"]))
    # augment names the jittered demo as the source: point back to the recorded one
    recorded = dict(zip(moved.index["demo_id"], moved.index["source_demo"], strict=True))
    index = copies.index.assign(source_demo=copies.index["source_demo"].map(recorded))
    return replace(
        train,
        index=pd.concat([train.index, index], ignore_index=True),
        scenes=pd.concat([train.scenes, copies.scenes], ignore_index=True),
        trajectories=pd.concat([train.trajectories, copies.trajectories], ignore_index=True),
    )


def shifted(demos: DemoSet, sigma_mm: float, up_axis: str, rng: np.random.Generator) -> DemoSet:
    """`demos` with every augmented copy (scene and trajectory together) moved by one
    horizontal offset ~ N(0, sigma_mm² I₂), drawn per copy in index order: rigid
    translations on top of the rotations; the recorded demos stay as they are."""
    assert demos.trajectories is not None and demos.stats is not None
    copies = demos.index["demo_id"][demos.index["source"] == "augment"].astype(str).to_numpy()
    horizontal = [c for c, u in zip(XYZ, axis_vector(up_axis), strict=True) if u == 0.0]
    offsets = rng.standard_normal((len(copies), 2)) * sigma_mm / demos.stats.scale
    by_copy = pd.DataFrame(offsets, columns=horizontal).assign(demo_id=copies)
    moved = []
    for table in (demos.scenes, demos.trajectories):
        shift = table[["demo_id"]].astype({"demo_id": str}).merge(by_copy, on="demo_id", how="left")
        out = table.copy()
        out[horizontal] = out[horizontal].to_numpy() + shift[horizontal].fillna(0.0).to_numpy()
        moved.append(out)
    return replace(demos, scenes=moved[0], trajectories=moved[1])


def val_scores(pred: pd.DataFrame, val: DemoSet) -> dict[str, dict[str, float]]:
    """Validation ADE in mm and NDQ per sub-task (mean over its demos), from a normalised
    prediction of the validation demos."""
    assert val.trajectories is not None and val.stats is not None
    both = pred.merge(val.trajectories, on=["demo_id", "step"], suffixes=("", "_true"))
    both = both.merge(val.index[["demo_id", "task"]], on="demo_id")
    err = np.linalg.norm(both[XYZ].to_numpy() - both[[f"{c}_true" for c in XYZ]].to_numpy(), axis=1)
    both["err_mm"] = err * val.stats.scale
    both["ndq"] = ndq(both[QUAT].to_numpy(), both[[f"{c}_true" for c in QUAT]].to_numpy())
    per_task = both.groupby(["task", "demo_id"])[["err_mm", "ndq"]].mean().groupby("task").mean()
    return {
        "ade_mm": {str(k): float(v) for k, v in per_task["err_mm"].items()},
        "ndq": {str(k): float(v) for k, v in per_task["ndq"].items()},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("name")
    ap.add_argument("seeds", help="comma-separated seeds of the manifest's runs")
    ap.add_argument("overrides", nargs="*", help="key=value (aug.key=value for augment)")
    ap.add_argument(
        "--members",
        type=int,
        default=1,
        help="train this many models (seeds 0..M-1) and score their mean prediction",
    )
    ap.add_argument("--log", default=str(HERE / "val_sweep.log"))
    args = ap.parse_args()
    params = yaml.safe_load((HERE / "params.yaml").read_text())
    entry, aug_entry = dict(params["models"]["tp_transformer"]), dict(params["augment"])
    # the keys that are neither model nor augment fields, with their defaults
    special: dict[str, Any] = {
        "import.position_only_types": [],
        "import.drop_objects": [],  # in addition to the import's own drop_objects
        "import.start_token": False,
        "jitter.scale": 0.0,  # ridge_jittered's scale; 0: augment_demos alone
        "shift.mm": 0.0,  # shifted's sigma; 0: no translations
    }
    for item in args.overrides:
        key, _, value = item.partition("=")
        if key in special:
            special[key] = yaml.safe_load(value)
            continue
        target = aug_entry if key.startswith("aug.") else entry
        target[key.removeprefix("aug.")] = yaml.safe_load(value)
    position_only = list(special["import.position_only_types"])
    dropped = list(special["import.drop_objects"])
    start_token = bool(special["import.start_token"])
    jitter = float(special["jitter.scale"])
    model_params = TransformerParams.model_validate(entry)
    aug = AugmentParams.model_validate(aug_entry)
    up = str(params["scene"]["up_axis"])
    torch.set_num_threads(int(params["train"]["threads"]))
    rows = []
    for seed in (int(s) for s in args.seeds.split(",")):
        run = HERE / params["benchmark"]["runs"] / str(seed) / "data" / "normalised"
        normalised = without_objects(
            without_orientation(
                DemoSet.read(run, NormStats.from_json(io.read_json(run / "stats.json"))),
                position_only,
            ),
            dropped,
        )
        if start_token:
            normalised = with_start_token(normalised)
        if jitter > 0:
            train = ridge_jittered(normalised, aug, up, np.random.default_rng(aug.seed), jitter)
        else:
            train = augment_demos(normalised, aug, up, np.random.default_rng(aug.seed))
        if float(special["shift.mm"]) > 0:
            train = shifted(train, float(special["shift.mm"]), up, np.random.default_rng(1))
        val = normalised.split("val")
        started = time.perf_counter()
        predictions, members = [], []
        for member in range(args.members):  # members differ only in their training seed
            model = TPTransformer(model_params).fit(train, val, np.random.default_rng(member))
            best = min(model.history_, key=lambda h: float(h["val_ade_mm"] or np.inf))
            predictions.append(model.predict(val.without_trajectories()))
            scores = val_scores(predictions[-1], val)
            members.append(
                {
                    "val_ade_mm": float(np.mean(list(scores["ade_mm"].values()))),
                    "best_epoch": best["epoch"],
                }
            )
        scores = val_scores(ensemble_mean(predictions), val)
        rows.append(
            {
                "seed": seed,
                "val_ade_mm": float(np.mean(list(scores["ade_mm"].values()))),
                "val_ndq": float(np.mean(list(scores["ndq"].values()))),
                "tasks": scores["ade_mm"],
                "members": members,
                "fit_s": round(time.perf_counter() - started, 1),
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    summary = (
        f"{args.name}: val ADE {np.mean([r['val_ade_mm'] for r in rows]):.2f} mm over seeds "
        f"{args.seeds}; overrides {args.overrides}; members {args.members}"
    )
    print(summary)
    with open(args.log, "a", encoding="utf-8") as log:
        log.write(summary + "  " + json.dumps(rows) + "\n")


if __name__ == "__main__":
    main()
