"""Validation-only experiments for the assembly benchmark's TP-Transformer (issue 7).

    python benchmarks/assembly/val_sweep.py NAME SEEDS [key=value ...]

e.g. `... offset 9871,9872,9873 output=offset_from_mean aug.angle_max_deg=360`. Keys are
fields of the benchmark's TP-Transformer network (the `models.tp_transformer` entry, or
`models.tp_transformer_ensemble.model`), or of `augment` with an `aug.` prefix, or
`import.position_only_types=[bolt, nut]` (what `import_poses.assembly.position_only_types`
does: those types' orientations become unknown; an entry `action_0/bolt` hides the type in
that sub-task only), or `import.drop_objects=[action_0/bin1]`
(those `<task>/<individual>` objects leave the scenes, on top of the import's own
`drop_objects`; the normalisation does not use scenes), or `import.start_token=true` (the
gripper's step-0 pose, known before the robot moves, as one more scene object), or
`jitter.scale=0.5` (`ridge_jittered`: each copy's scene is first jittered as the data's scenes
vary and its path moved by the ridge's answer, then rotated), or `shift.mm=30` (`shifted`: each
rotated copy also moved by a horizontal offset ~ N(0, 30² mm²)), or `warp.steps=1.5`
(`warped`: each copy's trajectory re-timed by a smooth monotone warp of about that many
steps), or `mixup.per_task=30 mixup.beta=1` (`mixed`: that many mixes of two recorded
train demos per sub-task, α ~ Beta(beta, beta), added unrotated), or `canonical.frame=jig1`
(`in_object_heading`: every demo turned by minus that object's heading) or
`canonical.orientation_frame=jig1` (only the gripper's quaternions turned so); values are
YAML. Run from the project root after `dvc repro benchmarks/assembly/dvc.yaml` (it reads each seed's
runs/<seed>/data/normalised and re-augments the train split itself). It trains
on the train split, scores the validation demos only (the test demos are never read), prints
one JSON line per seed and appends a summary line to --log.

`--members M` trains M models (training seeds 0..M-1) per data seed and scores their mean
prediction (default: the entry's members, 1 for `tp_transformer`; the benchmark's ensemble
draws its members' seeds from its own generator instead); the k-th of them gets the entry's
`member_overrides[k]` on top of the key=value overrides, and the gripper's quaternion is
averaged over the members that see every object orientation, as in the ensemble;
`--first-member K` starts the members' training seeds at K, and `--keep DIR` writes each
member's validation predictions there (`<seed>_member<k>.parquet`), so members of several
runs can be averaged afterwards. `--threads N` overrides `train.threads` (two runs at 1
thread each share 2 cores; compare rows measured with the same thread count and CPU only).

`val_sweep.log` holds this script's runs, one JSON line per experiment (some stopped once
their first seeds had answered). The table of every experiment so far, these and the
one-off scripts', with what each one found, is `benchmarks/assembly/EXPERIMENTS.md`: add
your row there too.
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

from schemas import TrajectoryRow
from schemas.params.prep import AugmentParams
from schemas.params.transformer import TransformerParams, member_config
from tptraj.benchmark import transformer_entry
from tptraj.cli import positive_int
from tptraj.data import DemoSet, read_stats
from tptraj.geometry import axis_vector, ndq, quat_about_axis, quat_slerp, yaw_about
from tptraj.importers import scenes_frame
from tptraj.io import write_table
from tptraj.models.ensemble import ensemble_mean
from tptraj.models.reference import RidgeBaseline, object_features
from tptraj.models.transformer import TPTransformer
from tptraj.prep.augment import augment_demos, rotate_about

HERE = Path(__file__).resolve().parent
XYZ, QUAT = ["x", "y", "z"], ["qx", "qy", "qz", "qw"]


def without_orientation(demos: DemoSet, object_types: list[str]) -> DemoSet:
    """`demos` with the orientation of every object of `object_types` unknown (identity); an
    entry "<task>/<type>" hides that type's orientation in that task only."""
    scenes = demos.scenes.copy()
    task = scenes[["demo_id"]].merge(demos.index[["demo_id", "task"]], on="demo_id", how="left")
    in_task = task["task"].astype(str).to_numpy() + "/" + scenes["object_type"].astype(str)
    hidden = (scenes["object_type"].isin(object_types) | in_task.isin(object_types)).to_numpy()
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
        w = state.pose.weights.reshape(features.shape[1], state.n_steps, dim)[..., :3]  # (P,T,3)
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


def warped(demos: DemoSet, max_steps: float, rng: np.random.Generator) -> DemoSet:
    """`demos` with every augmented copy's trajectory re-timed by its own smooth monotone
    warp τ(t) = t + Σ_k a_k sin(kπ t / (L − 1)), k = 1..3, a_k ~ U(−1, 1)·max_steps / k (the
    path and its ends kept, the pose at step t read at τ(t): positions linear, quaternions
    slerped between neighbouring steps); drawn per copy in index order. The demonstrator's
    speed within a phase is not fixed by the scene (error_anatomy.py: most of the error is
    along the path), so the copies tell the network that timing is noise, not scene. The
    recorded demos and every scene stay as they are."""
    assert demos.trajectories is not None
    copies = demos.index["demo_id"][demos.index["source"] == "augment"].astype(str).to_numpy()
    table = demos.trajectories.sort_values(["demo_id", "step"], kind="stable")
    ids = table["demo_id"].astype(str).to_numpy()
    # a copy: pandas may hand back a read-only view of its float block, written below
    poses = table[XYZ + QUAT].to_numpy(np.float64, copy=True)
    starts = {d: i for i, d in reversed(list(enumerate(ids)))}
    counts = pd.Series(ids).value_counts()
    k = np.arange(1, 4)
    for demo in copies:
        first, length = starts[demo], int(counts[demo])
        a = rng.uniform(-1.0, 1.0, 3) * max_steps / k
        t = np.arange(length, dtype=np.float64)
        tau = t + np.sin(np.pi * np.outer(t, k) / max(length - 1, 1)) @ a
        tau = np.maximum.accumulate(np.clip(tau, 0.0, length - 1))
        left = np.minimum(np.floor(tau).astype(int), length - 1)
        right = np.minimum(left + 1, length - 1)
        frac = tau - left
        rows = poses[first : first + length].copy()
        pos = rows[left, :3] * (1 - frac[:, None]) + rows[right, :3] * frac[:, None]
        quat = quat_slerp(rows[left, 3:], rows[right, 3:], frac)
        poses[first : first + length] = np.concatenate([pos, quat], axis=1)
    out = table.copy()
    out[XYZ + QUAT] = poses
    return replace(demos, trajectories=out.sort_index())


def mixed(demos: DemoSet, per_task: int, beta: float, rng: np.random.Generator) -> DemoSet:
    """`demos` (the augmented train split) plus `per_task` mixed demos per sub-task, each
    α·(recorded demo i) + (1 − α)·(recorded demo j) for a random pair i ≠ j of that sub-task's
    recorded train demos and α ~ Beta(beta, beta): object positions and the trajectory's
    positions interpolated per step, quaternions slerped (the phase alignment gives every demo
    of a sub-task the same length, so step t of one is step t of the other). Mixup in the
    recorded frame: new scenes laid out as the recorded ones are (the jig stays where it is),
    with paths that follow a per-step linear model between the two, as the ridges assume.
    Each counts as recorded (source_demo = itself) for the sign references and the hull, whose
    affine span the mixes do not leave (up to the slerp)."""
    assert demos.trajectories is not None
    index = demos.index
    recorded = index[demos.is_recorded]
    trajs = {str(k): v.sort_values("step") for k, v in demos.trajectories.groupby("demo_id")}
    scenes = {str(k): v.sort_values("individual") for k, v in demos.scenes.groupby("demo_id")}
    rows: list[dict[Any, Any]] = []
    scene_parts, traj_parts = [], []
    for _task, sub in recorded.groupby("task", sort=True):
        ids = sub["demo_id"].astype(str).to_list()
        for k in range(per_task):
            i, j = rng.choice(len(ids), size=2, replace=False)
            a = float(rng.beta(beta, beta))
            if a < 0.5:  # the dominant demo first, so the slerp starts at its sign
                i, j, a = j, i, 1.0 - a
            di, dj = ids[i], ids[j]
            si, sj = scenes[di], scenes[dj]
            if si["individual"].to_list() != sj["individual"].to_list():
                raise ValueError(f"mixed: {di} and {dj} hold different objects")
            ti, tj = trajs[di], trajs[dj]
            if len(ti) != len(tj):
                raise ValueError(f"mixed: {di} has {len(ti)} steps, {dj} {len(tj)}")
            name = f"{di}~mix{k:03d}"
            scene = si.assign(demo_id=name)
            scene[XYZ] = a * si[XYZ].to_numpy() + (1 - a) * sj[XYZ].to_numpy()
            scene[QUAT] = quat_slerp(si[QUAT].to_numpy(), sj[QUAT].to_numpy(), 1 - a)
            traj = ti.assign(demo_id=name)
            traj[XYZ] = a * ti[XYZ].to_numpy() + (1 - a) * tj[XYZ].to_numpy()
            traj[QUAT] = quat_slerp(ti[QUAT].to_numpy(), tj[QUAT].to_numpy(), 1 - a)
            row = sub[sub["demo_id"] == di].iloc[0].to_dict()
            rows.append({**row, "demo_id": name, "source": "augment", "source_demo": name})
            scene_parts.append(scene)
            traj_parts.append(traj)
    return replace(
        demos,
        index=pd.concat(
            [index, pd.DataFrame(rows).astype(index.dtypes.to_dict())], ignore_index=True
        ),
        scenes=pd.concat([demos.scenes, *scene_parts], ignore_index=True),
        trajectories=pd.concat([demos.trajectories, *traj_parts], ignore_index=True),
    )


def in_object_heading(
    demos: DemoSet, individual: str, up_axis: str, orientation_only: bool = False
) -> DemoSet:
    """`demos` with each demo (scene and trajectory) turned about the vertical line through
    `individual`'s position by minus that object's heading, so the object faces one way in
    every demo: a rotated copy maps back onto its recorded demo, shifted. Rigid, so ADE and
    NDQ are the same in this frame as in the world's. `orientation_only`: only the gripper's
    quaternions are turned (the scene and the positions stay in the world frame), so the
    network predicts the grasp's orientation relative to the object's heading."""
    up = axis_vector(up_axis)
    at = demos.scenes[demos.scenes["individual"] == individual].set_index("demo_id")
    missing = set(demos.demo_ids) - set(at.index.astype(str))
    if missing:
        raise ValueError(f"canonical.frame: {individual!r} is missing in {sorted(missing)[:3]}")
    heading = yaw_about(at[QUAT].to_numpy(), up)  # (N,)
    turn = pd.DataFrame(quat_about_axis(up, -heading), columns=QUAT, index=at.index)
    pivot = pd.DataFrame(at[XYZ].to_numpy(), columns=XYZ, index=at.index)
    out = []
    for table in (demos.scenes, demos.trajectories):
        assert table is not None
        if orientation_only and table is demos.scenes:
            out.append(table)
            continue
        keys = table["demo_id"].astype(str)
        q_rot, centre = turn.loc[list(keys)].to_numpy(), pivot.loc[list(keys)].to_numpy()
        known = table["has_orientation"].to_numpy(bool) if "has_orientation" in table else None
        points, quats = rotate_about(table[XYZ].to_numpy(), table[QUAT].to_numpy(), centre, q_rot)
        assert quats is not None
        if known is not None:  # unknown orientations stay identity
            quats[~known] = table[QUAT].to_numpy()[~known]
        moved = table.copy()
        moved[QUAT] = quats
        if not orientation_only:
            moved[XYZ] = points
        out.append(moved)
    return replace(demos, scenes=out[0], trajectories=out[1])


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
        type=positive_int,
        default=None,
        help="train this many models (seeds 0..M-1) and score their mean prediction "
        "(default: the benchmark entry's members)",
    )
    ap.add_argument(
        "--threads", type=positive_int, default=None, help="torch threads (default: train.threads)"
    )
    ap.add_argument(
        "--first-member",
        type=int,
        default=0,
        help="the first member's training seed (members: first..first+M-1; default 0)",
    )
    ap.add_argument(
        "--keep",
        default=None,
        help="folder for each member's validation predictions (<seed>_member<k>.parquet), "
        "to combine members of several runs afterwards",
    )
    ap.add_argument("--log", default=str(HERE / "val_sweep.log"))
    args = ap.parse_args()
    params = yaml.safe_load((HERE / "params.yaml").read_text())
    name, network, entry_members = transformer_entry(params["models"])
    entry, aug_entry = dict(network), dict(params["augment"])
    # the ensemble's members k = 0, 1, ... get its member_overrides[k] on top of `model`
    per_member = list(params["models"][name].get("member_overrides", []))
    n_members = entry_members if args.members is None else args.members
    # the keys that are neither model nor augment fields, with their defaults
    special: dict[str, Any] = {
        "import.position_only_types": [],
        "import.drop_objects": [],  # in addition to the import's own drop_objects
        "import.start_token": False,
        "jitter.scale": 0.0,  # ridge_jittered's scale; 0: augment_demos alone
        "shift.mm": 0.0,  # shifted's sigma; 0: no translations
        "warp.steps": 0.0,  # warped's amplitude; 0: the copies keep their demo's timing
        "mixup.per_task": 0,  # mixed's count per sub-task; 0: no mixed demos
        "mixup.beta": 1.0,  # mixed's Beta(beta, beta) for α
        "canonical.frame": None,  # in_object_heading's object; None: the world frame
        "canonical.orientation_frame": None,  # the same for the gripper's orientation only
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
    member_params = [member_config(model_params, per_member, k) for k in range(n_members)]
    aug = AugmentParams.model_validate(aug_entry)
    up = str(params["scene"]["up_axis"])
    threads = int(params["train"]["threads"]) if args.threads is None else args.threads
    torch.set_num_threads(threads)
    if args.keep is not None:
        Path(args.keep).mkdir(parents=True, exist_ok=True)
    rows = []
    for seed in (int(s) for s in args.seeds.split(",")):
        run = HERE / params["benchmark"]["runs"] / str(seed) / "data" / "normalised"
        stats = read_stats(run / "stats.json")
        normalised = without_objects(
            without_orientation(DemoSet.read(run, stats), position_only), dropped
        )
        if start_token:
            normalised = with_start_token(normalised)
        if jitter > 0:
            train = ridge_jittered(normalised, aug, up, np.random.default_rng(aug.seed), jitter)
        else:
            train = augment_demos(normalised, aug, up, np.random.default_rng(aug.seed))
        if float(special["shift.mm"]) > 0:
            train = shifted(train, float(special["shift.mm"]), up, np.random.default_rng(1))
        if float(special["warp.steps"]) > 0:
            train = warped(train, float(special["warp.steps"]), np.random.default_rng(2))
        if int(special["mixup.per_task"]) > 0:
            beta = float(special["mixup.beta"])
            train = mixed(train, int(special["mixup.per_task"]), beta, np.random.default_rng(3))
        val = normalised.split("val")
        if special["canonical.frame"] is not None:
            frame = str(special["canonical.frame"])
            train, val = (in_object_heading(d, frame, up) for d in (train, val))
        if special["canonical.orientation_frame"] is not None:
            frame = str(special["canonical.orientation_frame"])
            train, val = (in_object_heading(d, frame, up, True) for d in (train, val))
        started = time.perf_counter()
        predictions, members = [], []
        for k, member in enumerate(range(args.first_member, args.first_member + n_members)):
            model = TPTransformer(member_params[k])
            model.fit(train, val, np.random.default_rng(member))
            best = min(model.history_, key=lambda h: float(h["val_ade_mm"] or np.inf))
            predictions.append(model.predict(val.without_trajectories()))
            if args.keep is not None:
                path = Path(args.keep) / f"{seed}_member{member}.parquet"
                write_table(predictions[-1], TrajectoryRow, path)
            scores = val_scores(predictions[-1], val)
            members.append(
                {
                    "val_ade_mm": float(np.mean(list(scores["ade_mm"].values()))),
                    "best_epoch": best["epoch"],
                }
            )
        hidden = [p.hidden_orientation_types for p in member_params]
        scores = val_scores(ensemble_mean(predictions, hidden), val)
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
        f"{args.seeds}; overrides {args.overrides}; members {n_members}"
    )
    print(summary)
    with open(args.log, "a", encoding="utf-8") as log:
        log.write(summary + "  " + json.dumps(rows) + "\n")


if __name__ == "__main__":
    main()
