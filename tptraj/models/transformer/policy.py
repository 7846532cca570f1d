"""TPTransformer: the TrajectoryModel around the network — tensors from DemoSets, the ADE
loss, the training loop (early stopping, checkpoints, resume, DVCLive, progress bar) and
batched inference. Everything here works in normalised units; the base class converts.

Position-only data: a demo whose `index.has_orientation` is false contributes only
‖Δp‖ to the loss (its quaternion term of eq. 3.8 is dropped) and its predicted quaternion
is written as the identity (the artifact convention for "unknown"); objects whose
`scenes.has_orientation` is false enter with a zero quaternion slot (configuration.py).
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd
import torch
from pydantic import BaseModel
from safetensors.torch import load_file, save_file
from tqdm import tqdm

from schemas.params.transformer import TransformerParams
from tptraj import io
from tptraj.data import POSE, DemoSet
from tptraj.geometry import (
    quat_hemisphere_of,
    quat_mean_grouped,
    quat_normalise,
    quat_positive_w,
    quat_sign_free_mean,
    quat_to_matrix,
)
from tptraj.models.distill import distilled
from tptraj.models.hull import (
    DemoHull,
    WindowedHullBasis,
    fit_hull,
    project_windowed,
    windowed_hull_basis,
)
from tptraj.models.protocol import TrajectoryModel, register
from tptraj.models.transformer.configuration import (
    GRIPPER,
    POSE_WIDTH,
    NetworkConfig,
    Vocabulary,
)
from tptraj.models.transformer.modeling import TPTransformerNet

Precision = Literal["float32", "bfloat16"]
MICRO_BATCH = 64  # demos per forward/backward pass in training
PRIOR_KEY = "output_prior"  # the mean-pose prior's name in weights.safetensors
# DemoHull's arrays in weights.safetensors (with hull_projection)
HULL_KEYS = ("hull_mean", "hull_deviations", "hull_with_orientation")
# held while a network is initialised from torch's default generator, so that networks
# trained at once in several threads (tp_transformer_ensemble's parallel_members) each get
# the weights their own seed gives
_DEFAULT_GENERATOR_LOCK = threading.Lock()
# demos per forward pass at inference: small enough that a layer's activations stay in cache
# (measured on 2 cores, d_model 64, 150 steps: 32 → 2,400 traj/s, 512 → 1,660 in float32;
# bfloat16 peaks at 128, 3,500 traj/s)
PREDICT_CHUNK: dict[str, int] = {"float32": 32, "bfloat16": 128}


# --- tensors from DemoSets ---------------------------------------------------------------


@dataclass(frozen=True)
class Batch:
    """A padded set of demos. N demos, O objects, T steps, F token width."""

    demo_ids: list[str]
    objects: torch.Tensor  # (N, O, F)
    object_mask: torch.Tensor  # (N, O) bool, True = real object
    queries: torch.Tensor  # (N, T, F)
    step_mask: torch.Tensor  # (N, T) bool, True = real step
    orientation: torch.Tensor  # (N,) bool, the gripper's quaternion is known
    targets: torch.Tensor | None  # (N, T, 7) normalised poses, zero where padded
    task_cols: torch.Tensor  # (N,) int64, the token column of each demo's task

    def __len__(self) -> int:
        return len(self.demo_ids)

    def take(self, idx: torch.Tensor) -> Batch:
        ids = [self.demo_ids[i] for i in idx.tolist()]
        return Batch(
            ids,
            self.objects[idx],
            self.object_mask[idx],
            self.queries[idx],
            self.step_mask[idx],
            self.orientation[idx],
            None if self.targets is None else self.targets[idx],
            self.task_cols[idx],
        )


def rotation_references(
    demos: DemoSet,
) -> dict[tuple[str, str], tuple[float, float, float, float]]:
    """Per (task, object type): the sign-free mean rotation of the known object orientations
    in `demos`' recorded scenes (index.source_demo == demo_id: rotated copies would pull it
    toward their turns)."""
    recorded = demos.index.loc[demos.is_recorded, ["demo_id", "task"]]
    scenes = demos.scenes.merge(recorded, on="demo_id", how="inner")
    scenes = scenes[scenes["has_orientation"].to_numpy(bool)]
    out = {}
    for (task, object_type), rows in scenes.groupby(["task", "object_type"], sort=True):
        qx, qy, qz, qw = quat_sign_free_mean(rows[POSE[3:]].to_numpy(np.float64))
        out[(str(task), str(object_type))] = (float(qx), float(qy), float(qz), float(qw))
    return out


def aligned_scene_quaternions(
    scenes: pd.DataFrame, index: pd.DataFrame, vocab: Vocabulary
) -> np.ndarray:
    """scenes' quaternions (R, 4), each signed toward its (task, object type)'s reference
    (`Vocabulary.rotation_reference`). A rotated copy (index.source_demo ≠ demo_id, its
    recorded demo in `index`) takes the sign its recorded demo's object takes, so a copy's token
    is its demo's aligned token turned: continuous in the copy's angle, as the turn is."""
    task_of = dict(zip(index["demo_id"], index["task"], strict=True))
    source_of = dict(zip(index["demo_id"], index["source_demo"], strict=True))
    q = scenes[POSE[3:]].to_numpy(np.float64)
    ref = np.array(
        [
            vocab.reference_of(str(task_of[d]), str(o))
            for d, o in zip(scenes["demo_id"], scenes["object_type"], strict=True)
        ]
    ).reshape(-1, 4)
    flip = np.sum(q * ref, axis=1) < 0
    keys = list(zip(scenes["demo_id"], scenes["individual"], strict=True))
    own = dict(zip(keys, flip.tolist(), strict=True))
    for i, (d, ind) in enumerate(keys):
        src = source_of[d]
        if src != d and (src, ind) in own:
            flip[i] = own[(src, ind)]
    return np.where(flip[:, None], -q, q)


def vocabulary_of(
    train: DemoSet,
    object_rotation: str = "quaternion",
    hidden_orientation_types: Sequence[str] = (),
) -> Vocabulary:
    assert train.trajectories is not None
    t = train.trajectories.sort_values(["demo_id", "step"])
    dt = np.diff(t["t"].to_numpy(np.float64))
    dt = dt[dt > 0]
    rate = 1.0 / float(np.median(dt)) if len(dt) else 12.5
    steps = train.index.groupby("task")["n_steps"].agg(lambda n: int(n.mode().max()))
    return Vocabulary.from_data(
        list(train.scenes["object_type"].unique()),
        list(train.index["task"].unique()),
        int(train.index["n_steps"].max()),
        rate,
        {str(task): int(n) for task, n in steps.items()},
        object_rotation,
        rotation_references(train) if object_rotation == "quaternion_aligned" else None,
        hidden_orientation_types,
    )


def object_tokens(
    poses: np.ndarray,
    known: np.ndarray,
    type_cols: np.ndarray,
    task_cols: np.ndarray,
    mask: np.ndarray,
    vocab: Vocabulary,
) -> np.ndarray:
    """(N, O, F) object tokens [p, q | one-hot type | one-hot task (| R)]; padded slots stay
    zero. With `vocab.rotation_matrix` the q slot stays zero and R(q) fills the last 9.

    poses (N, O, 7) normalised [x, y, z, qx, qy, qz, qw]; known (N, O) bool — False zeroes
    the quaternion slot (orientation unknown), as do `vocab.hidden_orientation_types`;
    type_cols (N, O) and task_cols (N,) int token columns; mask (N, O) bool, True = a real
    object.
    """
    tokens = np.zeros((*mask.shape, vocab.token_width), np.float32)
    demo, slot = np.nonzero(mask)
    tokens[demo, slot, :3] = poses[demo, slot, :3]
    seen = ~np.isin(type_cols[demo, slot], vocab.hidden_type_columns)
    oriented = known[demo, slot] & seen  # the others keep a zero orientation: unknown
    demo_o, slot_o = demo[oriented], slot[oriented]
    if vocab.rotation_matrix:
        rot = quat_to_matrix(quat_normalise(poses[demo_o, slot_o, 3:7]))  # (n, 3, 3)
        tokens[demo_o, slot_o, vocab.first_rotation_column :] = rot.reshape(-1, 9)
    else:
        q = poses[demo_o, slot_o, 3:7]  # (n, 4)
        positive_w = vocab.object_rotation == "quaternion_positive_w"
        tokens[demo_o, slot_o, 3:7] = quat_positive_w(q) if positive_w else q
    tokens[demo, slot, type_cols[demo, slot]] = 1.0
    tokens[demo, slot, task_cols[demo]] = 1.0
    return tokens


def query_tokens(vocab: Vocabulary, task_cols: np.ndarray, n_steps: int) -> np.ndarray:
    """(N, T, F) decoder tokens: the gripper's type and the task, zero pose, at every step."""
    queries = np.zeros((len(task_cols), n_steps, vocab.token_width), np.float32)
    queries[:, :, POSE_WIDTH + vocab.object_types.index(GRIPPER)] = 1.0
    queries[np.arange(len(task_cols)), :, task_cols] = 1.0
    return queries


def encode(demos: DemoSet, vocab: Vocabulary) -> Batch:
    """Token tensors for every demo of `demos` (normalised units), in index order."""
    index = demos.index.reset_index(drop=True)
    n = len(index)
    row_of = {d: i for i, d in enumerate(index["demo_id"])}
    task_col = np.array(
        [
            vocab.task_column(task, f"index row {i} (demo {d!r})")
            for i, (d, task) in enumerate(zip(index["demo_id"], index["task"], strict=True))
        ],
        dtype=np.int64,
    )
    scenes = demos.scenes
    demo_row = scenes["demo_id"].map(row_of).to_numpy()
    keep = ~pd.isna(demo_row)
    scenes, demo_row = scenes[keep], demo_row[keep].astype(np.int64)
    slot = scenes.groupby("demo_id", sort=False).cumcount().to_numpy(np.int64)
    n_obj = int(slot.max()) + 1 if len(slot) else 1
    poses = np.zeros((n, n_obj, 7))
    poses[demo_row, slot] = scenes[POSE].to_numpy(np.float64)
    if vocab.object_rotation == "quaternion_aligned":
        poses[demo_row, slot, 3:] = aligned_scene_quaternions(scenes, index, vocab)
    known = np.zeros((n, n_obj), bool)
    known[demo_row, slot] = scenes["has_orientation"].to_numpy(bool)
    type_cols = np.zeros((n, n_obj), np.int64)
    type_cols[demo_row, slot] = [
        vocab.type_column(o, f"scenes: demo {d!r}, individual {ind!r}")
        for d, ind, o in zip(
            scenes["demo_id"], scenes["individual"], scenes["object_type"], strict=True
        )
    ]
    mask = np.zeros((n, n_obj), bool)
    mask[demo_row, slot] = True
    empty = np.flatnonzero(~mask.any(axis=1))
    if len(empty):
        raise ValueError(f"scenes: demo {index['demo_id'][empty[0]]!r} has no objects")
    objects = object_tokens(poses, known, type_cols, task_col, mask, vocab)

    steps = index["n_steps"].to_numpy(np.int64)
    t_max = int(steps.max())
    step_mask = np.arange(t_max)[None, :] < steps[:, None]

    targets = None
    if demos.trajectories is not None:
        tr = demos.trajectories
        rows = tr["demo_id"].map(row_of).to_numpy()
        ok = ~pd.isna(rows)
        full = np.zeros((n, t_max, 7), np.float32)
        full[rows[ok].astype(np.int64), tr["step"].to_numpy(np.int64)[ok]] = tr.loc[
            ok, POSE
        ].to_numpy(np.float64)
        targets = torch.from_numpy(full)
    return Batch(
        list(index["demo_id"]),
        torch.from_numpy(objects),
        torch.from_numpy(mask),
        torch.from_numpy(query_tokens(vocab, task_col, t_max)),
        torch.from_numpy(step_mask),
        torch.from_numpy(index["has_orientation"].to_numpy(bool, copy=True)),
        targets,
        torch.from_numpy(task_col),
    )


def mean_prior(data: Batch, vocab: Vocabulary) -> torch.Tensor:
    """(n_tasks, T_max, 7) per-task, per-step mean pose of `data`'s targets (normalised):
    positions averaged, quaternions sign-aligned and averaged (demos without orientation left
    out; identity where no demo has one). Steps past a task's longest demo repeat its last
    mean, so a longer request continues from where the demonstrations ended."""
    assert data.targets is not None
    n_tasks, t_max = len(vocab.tasks), data.step_mask.shape[1]
    task = (data.task_cols - vocab.first_task_column).numpy()
    targets, valid = data.targets.numpy().astype(np.float64), data.step_mask.numpy()
    prior = np.zeros((n_tasks, t_max, 7))
    prior[..., 6] = 1.0
    demo, step = np.nonzero(valid)
    label = task[demo] * t_max + step
    counts = np.bincount(label, minlength=n_tasks * t_max)
    sums = np.zeros((n_tasks * t_max, 3))
    np.add.at(sums, label, targets[demo, step, :3])
    seen = counts > 0
    flat = prior.reshape(-1, 7)
    flat[seen, :3] = sums[seen] / counts[seen, None]
    with_q = data.orientation.numpy()[demo]
    if with_q.any():
        present, groups = np.unique(label[with_q], return_inverse=True)
        q = targets[demo[with_q], step[with_q], 3:]
        flat[present, 3:] = quat_mean_grouped(q, groups, len(present))
    for k in range(n_tasks):  # repeat the last seen step
        steps = np.flatnonzero(seen.reshape(n_tasks, t_max)[k])
        if len(steps):
            prior[k, steps[-1] + 1 :] = prior[k, steps[-1]]
    return torch.from_numpy(prior.astype(np.float32))


def recorded_hull(train: DemoSet, data: Batch, vocab: Vocabulary) -> DemoHull:
    """The hull of `train`'s recorded demos (not its augmented copies); `data` = encode(train)."""
    assert data.targets is not None
    recorded = train.is_recorded  # data's rows are train's index rows, in order (encode)
    task = (data.task_cols - vocab.first_task_column).numpy()
    missing = sorted(set(range(len(vocab.tasks))) - set(task[recorded].tolist()))
    if missing:
        raise ValueError(
            "hull_projection: expected recorded demos (index.source_demo == demo_id) of every "
            f"task, got none of {[vocab.tasks[k] for k in missing]}"
        )
    return fit_hull(
        data.targets.numpy()[recorded],
        data.step_mask.numpy()[recorded],
        data.orientation.numpy()[recorded],
        task[recorded],
        len(vocab.tasks),
    )


# --- loss and metrics --------------------------------------------------------------------


def ade_per_demo(
    pred: torch.Tensor,
    target: torch.Tensor,
    step_mask: torch.Tensor,
    orientation: torch.Tensor,
    orientation_weight: float = 1.0,
    orientation_loss: str = "joint",
) -> torch.Tensor:
    """Thesis eq. 3.8 per demo over its valid steps: mean_t sqrt(‖Δp‖² + w²‖Δq‖²), w = 1 there
    (`orientation_loss` "joint"); "separate": mean_t (‖Δp‖ + w‖Δq‖).

    pred, target (B, T, 7); step_mask (B, T); orientation (B,) — False drops the ‖Δq‖ term.
    Returns (B,). The 1e-12 keeps the gradient finite where a step is matched exactly.
    """
    dp2 = ((pred[..., :3] - target[..., :3]) ** 2).sum(-1)  # (B, T)
    dq2 = ((pred[..., 3:] - target[..., 3:]) ** 2).sum(-1) * orientation[:, None]  # (B, T)
    if orientation_loss == "joint":
        err = torch.sqrt(dp2 + dq2 * orientation_weight**2 + 1e-12)  # (B, T)
    elif orientation_loss == "separate":
        # the joint root lets ‖Δq‖ ≪ ‖Δp‖ steps give orientation almost no gradient
        dq = torch.sqrt(dq2 + 1e-12) * orientation[:, None]
        err = torch.sqrt(dp2 + 1e-12) + orientation_weight * dq
    else:
        raise ValueError(
            f"orientation_loss: expected 'joint' or 'separate', got {orientation_loss!r}"
        )
    err = err * step_mask
    return err.sum(1) / step_mask.sum(1)


def position_metrics(pred: torch.Tensor, batch: Batch) -> tuple[float, float | None]:
    """(mean position ADE in normalised units, mean NDQ over demos with orientation or None)."""
    assert batch.targets is not None
    m = batch.step_mask.float()
    dp = torch.linalg.vector_norm(pred[..., :3] - batch.targets[..., :3], dim=-1)  # (B, T)
    ade = float(((dp * m).sum(1) / m.sum(1)).mean())
    if not bool(batch.orientation.any()):
        return ade, None
    q, q_true = pred[..., 3:], batch.targets[..., 3:]
    d = torch.minimum(
        torch.linalg.vector_norm(q - q_true, dim=-1), torch.linalg.vector_norm(q + q_true, dim=-1)
    )  # (B, T)
    ndq = (d * m).sum(1) / m.sum(1)
    return ade, float(ndq[batch.orientation].mean())


def learning_rate(params: TransformerParams, epoch: int) -> float:
    """Linear warm-up over `warmup_epochs`, then constant or cosine down to lr·min_lr_ratio."""
    if epoch < params.warmup_epochs:
        return params.lr * (epoch + 1) / (params.warmup_epochs + 1)
    if params.lr_schedule == "constant":
        return params.lr
    span = max(1, params.max_epochs - params.warmup_epochs)
    progress = min(1.0, (epoch - params.warmup_epochs) / span)
    low = params.lr * params.min_lr_ratio
    return low + 0.5 * (params.lr - low) * (1.0 + math.cos(math.pi * progress))


# --- checkpoints ---------------------------------------------------------------------------


@dataclass
class TrainState:
    """Everything but tensors that a resumed run needs (stored as JSON)."""

    epoch: int = 0
    bad_epochs: int = 0
    # [score, epoch] of the weights kept for `average_best_epochs`, best first (ties: the
    # earlier epoch), so the first is the best epoch so far
    kept: list[list[float]] = field(default_factory=list)
    elapsed_s: float = 0.0
    history: list[dict[str, float | None]] = field(default_factory=list)

    @property
    def best_score(self) -> float:
        return self.kept[0][0] if self.kept else math.inf

    @property
    def best_epoch(self) -> int:
        return int(self.kept[0][1]) if self.kept else 0


def _code_version() -> str:
    """Hash of the source of the code that decides what a run trains beyond what its
    fingerprint holds: a checkpoint made by other code is not resumed (a changed model or
    training loop with an unchanged config must train afresh). Besides the transformer's own
    modules that is the geometry and the hull, which score the validation predictions that
    choose the kept epochs; code whose output the fingerprint holds as data (the encoded
    demos: tptraj.data, distill) need not be hashed."""
    import inspect
    import sys

    from tptraj import geometry
    from tptraj.models import hull
    from tptraj.models.transformer import configuration, modeling

    h = hashlib.sha256(torch.__version__.encode())
    for module in (configuration, modeling, sys.modules[__name__], hull, geometry):
        h.update(inspect.getsource(module).encode())
    return h.hexdigest()


CODE_VERSION = _code_version()


def fingerprint(*parts: Any) -> str:
    """A run's identity: the code, config, vocabulary, seed and training tensors."""
    h = hashlib.sha256()
    for part in parts:
        if isinstance(part, torch.Tensor):
            h.update(part.numpy().tobytes())
        else:
            h.update(json.dumps(part, sort_keys=True).encode())
    return h.hexdigest()


def save_checkpoint(
    path: Path,
    net: TPTransformerNet,
    kept: list[dict[str, torch.Tensor]],
    opt: torch.optim.Optimizer,
    masks: torch.Generator,
    shuffle: torch.Generator,
    state: TrainState,
    run_id: str,
) -> None:
    """One atomic safetensors file: weights, the kept best weights, Adam moments, the dropout
    and shuffle generators' states; the scalar state and optimizer hyperparameters as JSON in
    its metadata (no pickle)."""
    tensors = {f"model.{k}": v.detach().clone() for k, v in net.state_dict().items()}
    for rank, weights in enumerate(kept):
        tensors |= {f"kept{rank}.{k}": v.clone() for k, v in weights.items()}
    opt_state = opt.state_dict()
    for i, slots in opt_state["state"].items():
        for name, value in slots.items():
            tensors[f"opt.{i}.{name}"] = torch.as_tensor(value).clone()
    tensors["rng.dropout"] = masks.get_state()
    tensors["rng.shuffle"] = shuffle.get_state()
    meta = {
        "run_id": run_id,
        "state": json.dumps(state.__dict__),
        "param_groups": json.dumps(opt_state["param_groups"]),
    }
    with io.atomic_path(path, ".safetensors") as tmp:
        save_file(tensors, str(tmp), metadata=meta)


def load_checkpoint(
    path: Path,
    net: TPTransformerNet,
    opt: torch.optim.Optimizer,
    masks: torch.Generator,
    shuffle: torch.Generator,
) -> tuple[TrainState, list[dict[str, torch.Tensor]]]:
    from safetensors import safe_open

    with safe_open(str(path), framework="pt") as f:
        meta = f.metadata()
    tensors = load_file(str(path))
    net.load_state_dict({k[6:]: v for k, v in tensors.items() if k.startswith("model.")})
    state = TrainState(**json.loads(meta["state"]))
    kept = [
        {k.split(".", 1)[1]: v for k, v in tensors.items() if k.startswith(f"kept{rank}.")}
        for rank in range(len(state.kept))
    ]
    slots: dict[int, dict[str, torch.Tensor]] = {}
    for key, value in tensors.items():
        if key.startswith("opt."):
            _, i, name = key.split(".", 2)
            slots.setdefault(int(i), {})[name] = value
    opt.load_state_dict({"state": slots, "param_groups": json.loads(meta["param_groups"])})
    masks.set_state(tensors["rng.dropout"])
    shuffle.set_state(tensors["rng.shuffle"])
    return state, kept


def keep_best(
    kept: list[dict[str, torch.Tensor]],
    state: TrainState,
    score: float,
    net: TPTransformerNet,
    k: int,
) -> None:
    """Insert this epoch's weights into the k best so far (`kept`, best first, ties to the
    earlier epoch), in place."""
    if not score < math.inf:  # nan or inf: never kept, as never best
        return
    rank = sum(1 for s, _ in state.kept if s <= score)
    if rank >= k:
        return
    state.kept.insert(rank, [score, state.epoch])
    kept.insert(rank, {n: v.detach().clone() for n, v in net.state_dict().items()})
    del state.kept[k:], kept[k:]


def mean_weights(kept: list[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    """The element-wise mean of state dicts (the first one itself when there is one)."""
    if len(kept) == 1:
        return kept[0]
    return {n: torch.stack([w[n] for w in kept]).mean(0) for n in kept[0]}


def log_history(live: Any, rows: list[dict[str, float | None]]) -> None:
    """Log training-history rows to DVCLive (or anything with its `log_metric` and
    `next_step`), one step per row."""
    for row in rows:
        for key in ("train_loss", "val_ade_mm", "val_ndq", "lr"):
            if row.get(key) is not None:
                live.log_metric(key, row[key])
        live.next_step()


def checkpoint_run_id(path: Path) -> str | None:
    from safetensors import safe_open

    if not path.exists():
        return None
    with safe_open(str(path), framework="pt") as f:
        return f.metadata().get("run_id")


# --- the model -----------------------------------------------------------------------------


@register
class TPTransformer(TrajectoryModel):
    """Thesis §3.4 TP-Transformer. After fit: `net_`, `vocab_`, `history_`."""

    name = "tp_transformer"
    config_class = TransformerParams
    trains_on_augmented = True
    config: TransformerParams

    def __init__(self, config: BaseModel | None = None) -> None:
        super().__init__(config)
        # derived from net_ at inference (bfloat16 copy, first decoder blocks); reset on fit/load
        self._inference_cache: dict[Any, Any] = {}
        self.prior_: torch.Tensor | None = None  # (n_tasks, T_max, 7) for offset_from_mean
        self.hull_: DemoHull | None = None  # with hull_projection

    def _fit(self, train: DemoSet, val: DemoSet | None, rng: np.random.Generator) -> None:
        p, ctx = self.config, self.fit_context
        if p.distill is not None:  # the new targets enter the run's fingerprint below
            train = distilled(train, val, p.distill.weight)
        vocab = vocabulary_of(train, p.object_rotation, p.hidden_orientation_types)
        cfg = NetworkConfig.from_params(p, vocab)
        data = encode(train, vocab)
        val_data = encode(val, vocab) if val is not None and len(val) else None
        if val_data is not None and val_data.targets is None:
            raise ValueError(f"{self.name}.fit: the validation set has no trajectories")
        seed = int(rng.integers(2**62))
        assert data.targets is not None and self.stats_ is not None
        hull = p.hull_projection
        run_id = fingerprint(
            CODE_VERSION,
            # the projection acts on the trained network's output: another one trains the same
            # (unless the epoch is chosen on the projected prediction)
            p.model_dump(
                mode="json",
                exclude=None if hull is not None and hull.select_epoch else {"hull_projection"},
            ),
            vocab.to_json(),
            seed,
            data.objects,
            data.targets,
            *(() if val_data is None else (val_data.objects, val_data.targets)),
        )
        scale = self.stats_.scale
        # our seeds never leak into global state; the dropout masks continue the stream that
        # initialised the weights, from the network's own generator
        with _DEFAULT_GENERATOR_LOCK, torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            net = TPTransformerNet(cfg)
            masks = torch.Generator()
            masks.set_state(torch.get_rng_state())
        net.use_generator(masks)
        self.prior_ = None
        if p.output == "offset_from_mean":  # start from the mean: a zero offset
            self.prior_ = mean_prior(data, vocab)
            torch.nn.init.zeros_(net.head.weight)
            torch.nn.init.zeros_(net.head.bias)
        opt_class = torch.optim.AdamW if p.weight_decay > 0 else torch.optim.Adam
        opt = opt_class(net.parameters(), lr=p.lr, weight_decay=p.weight_decay)
        shuffle = torch.Generator().manual_seed(seed ^ 0x5EED)
        state = TrainState()
        # the weights to keep if no epoch scores below infinity
        initial = {k: v.detach().clone() for k, v in net.state_dict().items()}
        kept: list[dict[str, torch.Tensor]] = []
        ckpt = None if ctx.run_dir is None else Path(ctx.run_dir) / "last.safetensors"
        if ckpt is not None:
            Path(ctx.run_dir or ".").mkdir(parents=True, exist_ok=True)
            io.write_json(
                {
                    "model": self.name,
                    "config": p.model_dump(mode="json"),
                    "vocabulary": vocab.to_json(),
                    "network": cfg.to_json(),
                    "run_id": run_id,
                },
                ckpt.parent / "config.json",
            )
            if checkpoint_run_id(ckpt) == run_id:
                state, kept = load_checkpoint(ckpt, net, opt, masks, shuffle)
        self.resumed_s_ = state.elapsed_s
        if ctx.live is not None:  # a resumed run redraws its curves from the start
            log_history(ctx.live, state.history)
        self.vocab_ = vocab
        self.hull_ = None if hull is None else recorded_hull(train, data, vocab)
        self._inference_cache = {}
        self._train_loop(net, opt, masks, shuffle, state, kept, data, val_data, scale, ckpt, run_id)
        net.load_state_dict(mean_weights(kept) if kept else initial)
        net.use_generator(None)
        net.eval()
        self.net_, self.vocab_, self.history_ = net, vocab, state.history
        self._inference_cache = {}

    def _train_loop(
        self,
        net: TPTransformerNet,
        opt: torch.optim.Optimizer,
        masks: torch.Generator,
        shuffle: torch.Generator,
        state: TrainState,
        kept: list[dict[str, torch.Tensor]],
        data: Batch,
        val_data: Batch | None,
        scale: float,
        ckpt: Path | None,
        run_id: str,
    ) -> None:
        p, ctx = self.config, self.fit_context
        n = len(data)
        size = n if p.batch_size is None else min(p.batch_size, n)
        bar = tqdm(
            total=p.max_epochs,
            initial=state.epoch,
            disable=not ctx.progress,
            desc=self.name,
            unit="epoch",
            dynamic_ncols=True,
        )
        started = time.perf_counter() - state.elapsed_s
        stop = state.bad_epochs >= p.patience
        while state.epoch < p.max_epochs and not stop:
            lr = learning_rate(p, state.epoch)
            for group in opt.param_groups:
                group["lr"] = lr
            net.train()
            total = 0.0
            for idx in torch.randperm(n, generator=shuffle).split(size):
                opt.zero_grad(set_to_none=True)
                # a batch larger than MICRO_BATCH accumulates the gradient of its mean loss
                # over parts: the same update in bounded memory (the thesis's full batch of
                # ~900 demos would need > 24 GB of activations at once)
                for part in idx.split(MICRO_BATCH):
                    b = data.take(part)
                    assert b.targets is not None
                    prior = self._prior_rows(b.task_cols, b.step_mask.shape[1])
                    pred = net(b.objects, b.object_mask, b.queries, b.step_mask, prior)
                    per_demo = ade_per_demo(
                        pred,
                        b.targets,
                        b.step_mask,
                        b.orientation,
                        p.orientation_weight,
                        p.orientation_loss,
                    )
                    loss = per_demo.sum() / len(idx)
                    loss.backward()
                    total += float(loss.detach()) * len(idx)
                if p.grad_clip is not None:
                    torch.nn.utils.clip_grad_norm_(net.parameters(), p.grad_clip)
                opt.step()
            state.epoch += 1
            row: dict[str, float | None] = {
                "epoch": state.epoch,
                "train_loss": total / n,
                "lr": lr,
                "val_ade_mm": None,
                "val_ndq": None,
            }
            if val_data is not None:
                net.eval()
                with torch.inference_mode():
                    pv = net(
                        val_data.objects,
                        val_data.object_mask,
                        val_data.queries,
                        val_data.step_mask,
                        self._prior_rows(val_data.task_cols, val_data.step_mask.shape[1]),
                    )
                if p.hull_projection is not None and p.hull_projection.select_epoch:
                    pv = self._projected_batch(pv, val_data)
                ade, row["val_ndq"] = position_metrics(pv, val_data)
                row["val_ade_mm"] = ade * scale
            score = row["val_ade_mm"] if row["val_ade_mm"] is not None else total / n
            assert score is not None
            state.bad_epochs = 0 if score < state.best_score else state.bad_epochs + 1
            keep_best(kept, state, score, net, p.average_best_epochs)
            state.elapsed_s = time.perf_counter() - started
            row["time_s"] = state.elapsed_s
            state.history.append(row)
            stop = state.bad_epochs >= p.patience or (
                p.time_budget_s is not None and state.elapsed_s >= p.time_budget_s
            )
            if ckpt is not None and (
                state.epoch % p.checkpoint_every == 0 or stop or state.epoch == p.max_epochs
            ):
                save_checkpoint(ckpt, net, kept, opt, masks, shuffle, state, run_id)
            if ctx.live is not None:
                log_history(ctx.live, [row])
            bar.update(1)
            bar.set_postfix(
                loss=f"{total / n:.4f}",
                val_ade=("-" if row["val_ade_mm"] is None else f"{row['val_ade_mm']:.2f}mm"),
                best=f"{state.best_epoch}",
            )
            if ctx.on_epoch_end is not None:
                ctx.on_epoch_end(state.epoch)
        bar.close()

    # --- inference and persistence ---------------------------------------------------------

    def _predict(self, request: DemoSet) -> pd.DataFrame:
        b = encode(request, self.vocab_)
        steps = b.step_mask.sum(1).numpy()
        pred = self._infer(b.objects, b.object_mask, b.task_cols.numpy(), steps)  # (N, T, 7)
        pred[~b.orientation.numpy(), :, 3:] = (0.0, 0.0, 0.0, 1.0)
        demo_idx, step = np.nonzero(b.step_mask.numpy())
        out = pd.DataFrame(pred[demo_idx, step], columns=POSE)
        out.insert(0, "t", step / self.vocab_.rate_hz)
        out.insert(0, "step", step.astype(np.int64))
        out.insert(0, "demo_id", np.asarray(b.demo_ids, dtype=object)[demo_idx])
        return out

    def predict_arrays(
        self,
        poses: np.ndarray,
        object_types: Sequence[str],
        task: str,
        n_steps: int | None = None,
        has_orientation: Sequence[bool] | None = None,
        precision: Precision = "float32",
    ) -> np.ndarray:
        """The fast path, without tables: gripper poses for scenes given as arrays.

        poses (N, O, 7) or (O, 7): world [x, y, z (mm), qx, qy, qz, qw] of the same O objects
        in every scene, in any order; object_types (O,): their types; task: one task for all
        scenes; n_steps: the trajectory length (default: the task's training length);
        has_orientation (O,): False where an object's quaternion is unknown (default: all
        known); precision "bfloat16" runs the network in bfloat16 (faster on CPUs with AMX or
        AVX512-BF16, ~1e-2 relative error). Returns (N, T, 7) or (T, 7) world poses.
        """
        self._check_fitted()
        assert self.stats_ is not None
        arr = np.asarray(poses, np.float64)
        single = arr.ndim == 2
        arr = arr[None] if single else arr
        n_obj = len(object_types)
        if arr.ndim != 3 or arr.shape[1:] != (n_obj, 7):
            raise ValueError(
                f"poses: expected shape (N, {n_obj}, 7) or ({n_obj}, 7) for {n_obj} object "
                f"types, got {np.shape(poses)}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError("poses: expected finite values, got NaN or inf")
        task_col = self.vocab_.task_column(task, "task")
        length = self.vocab_.steps_of(task) if n_steps is None else int(n_steps)
        if length < 1:
            raise ValueError(f"n_steps: expected ≥ 1, got {n_steps}")
        known = np.ones(n_obj, bool) if has_orientation is None else np.asarray(has_orientation)
        if known.shape != (n_obj,):
            raise ValueError(f"has_orientation: expected {n_obj} values, got {known.shape}")
        n = len(arr)
        normalised = arr.copy()
        normalised[..., :3] = self.stats_.forward_positions(arr[..., :3])
        normalised[..., 3:] /= np.linalg.norm(arr[..., 3:], axis=-1, keepdims=True) + 1e-300
        vocab = self.vocab_
        if vocab.object_rotation == "quaternion_aligned":
            ref = np.array([vocab.reference_of(task, str(o)) for o in object_types]).reshape(-1, 4)
            normalised[..., 3:] = quat_hemisphere_of(normalised[..., 3:], ref)  # ref (O, 4)
        cols = [vocab.type_column(o, f"object_types[{i}]") for i, o in enumerate(object_types)]
        task_cols = np.full(n, task_col, np.int64)
        mask = np.ones((n, n_obj), bool)
        tokens = object_tokens(
            normalised,
            np.broadcast_to(known, (n, n_obj)),
            np.broadcast_to(np.asarray(cols, np.int64), (n, n_obj)),
            task_cols,
            mask,
            self.vocab_,
        )
        pred = self._infer(
            torch.from_numpy(tokens),
            torch.from_numpy(mask),
            task_cols,
            np.full(n, length),
            precision,
        )
        pred[..., :3] = self.stats_.inverse_positions(pred[..., :3])
        pred[..., 3:] = quat_normalise(pred[..., 3:])
        return pred[0] if single else pred

    def _infer(
        self,
        objects: torch.Tensor,
        object_mask: torch.Tensor,
        task_cols: np.ndarray,
        steps: np.ndarray,
        precision: Precision = "float32",
    ) -> np.ndarray:
        """(N, T_max, 7) float64 normalised poses, zero past each demo's length.

        objects (N, O, F), object_mask (N, O); task_cols, steps (N,). Demos are decoded in
        groups of one task and one length, so no step is padded and the scene-independent
        first decoder block comes from the cache.
        """
        net = self._network(precision)
        dtype = next(net.parameters()).dtype
        out = np.zeros((len(steps), int(steps.max()) if len(steps) else 0, 7))
        keys = np.stack([task_cols, steps], axis=1)
        with torch.inference_mode():
            for task_col, length in np.unique(keys, axis=0):
                group = np.flatnonzero((keys[:, 0] == task_col) & (keys[:, 1] == length))
                stream, step_allowed = self._query_stream(net, int(task_col), int(length))
                chunk = PREDICT_CHUNK[precision]
                for start in range(0, len(group), chunk):
                    idx = torch.from_numpy(group[start : start + chunk])
                    memory, allowed = net.encode_scene(objects[idx].to(dtype), object_mask[idx])
                    prior = self._prior_rows(torch.tensor([int(task_col)]), int(length))
                    prior = None if prior is None else prior.to(dtype)
                    pred = net.decode(stream, step_allowed, memory, allowed, int(length), prior)
                    out[idx.numpy(), :length] = pred.to(torch.float64).numpy()
        self._project_rows(out, task_cols, steps)
        return out

    def _projected(self, poses: np.ndarray, task_col: int) -> np.ndarray:
        """poses (B, L, 7) of one task, moved toward its hull (unchanged without one); the
        hull's basis at this length is cached (an SVD, as costly as decoding one scene)."""
        hull, how = self.hull_, self.config.hull_projection
        if hull is None or how is None:
            return poses
        key = ("hull", task_col, poses.shape[1])
        if key not in self._inference_cache:
            task = task_col - self.vocab_.first_task_column
            self._inference_cache[key] = windowed_hull_basis(
                hull, task, poses.shape[1], how.quaternion_weight, how.windows
            )
        basis = self._inference_cache[key]
        assert isinstance(basis, WindowedHullBasis)
        return project_windowed(poses, basis, how.position_residual, how.orientation_residual)

    def _project_rows(self, poses: np.ndarray, task_cols: np.ndarray, lengths: np.ndarray) -> None:
        """poses (N, T_max, 7) float64 of demos of tasks task_cols and lengths (N,), each moved
        in place toward its task's hull over its own steps (the padding stays as it was)."""
        if self.hull_ is None or self.config.hull_projection is None:
            return
        keys = np.stack([task_cols, lengths], axis=1)
        for task_col, length in np.unique(keys, axis=0):
            group = np.flatnonzero((keys[:, 0] == task_col) & (keys[:, 1] == length))
            poses[group, :length] = self._projected(poses[group, :length], int(task_col))

    def _projected_batch(self, pred: torch.Tensor, batch: Batch) -> torch.Tensor:
        """pred (B, T_max, 7) of `batch`'s demos, each moved toward its task's hull."""
        out = pred.detach().to(torch.float64).numpy().copy()
        self._project_rows(out, batch.task_cols.numpy(), batch.step_mask.sum(1).numpy())
        return torch.from_numpy(out).to(pred.dtype)

    def _network(self, precision: Precision) -> TPTransformerNet:
        if precision == "float32":
            return self.net_
        if precision != "bfloat16":
            raise ValueError(f"precision: expected 'float32' or 'bfloat16', got {precision!r}")
        if "bf16" not in self._inference_cache:
            self._inference_cache["bf16"] = copy.deepcopy(self.net_).to(torch.bfloat16).eval()
        net = self._inference_cache["bf16"]
        assert isinstance(net, TPTransformerNet)
        return net

    def _query_stream(
        self, net: TPTransformerNet, task_col: int, length: int
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The first decoder block's output (1, J, D) for one task and length, and the step
        attention mask, cached: they depend on neither the scene nor the batch."""
        key = (id(net), task_col, length)
        if key not in self._inference_cache:
            queries = query_tokens(self.vocab_, np.array([task_col]), length)
            dtype = next(net.parameters()).dtype
            with torch.inference_mode():
                self._inference_cache[key] = net.query_stream(
                    torch.from_numpy(queries).to(dtype), torch.ones(1, length, dtype=torch.bool)
                )
        cached = self._inference_cache[key]
        assert isinstance(cached, tuple)
        return cached

    def _prior_rows(self, task_cols: torch.Tensor, length: int) -> torch.Tensor | None:
        """(B, length, 7) mean-pose prior of each row's task (None for `output: pose`)."""
        if self.prior_ is None:
            return None
        prior = self.prior_[task_cols - self.vocab_.first_task_column]  # (B, T_max, 7)
        if length > prior.shape[1]:  # hold the last mean pose
            prior = torch.cat([prior, prior[:, -1:].expand(-1, length - prior.shape[1], -1)], 1)
        return prior[:, :length]

    def _save_state(self, directory: Path) -> None:
        weights = {k: v.detach().contiguous() for k, v in self.net_.state_dict().items()}
        if self.prior_ is not None:  # not a network weight: stored beside them
            weights[PRIOR_KEY] = self.prior_.contiguous()
        if self.hull_ is not None:
            hull = (self.hull_.mean, self.hull_.deviations, self.hull_.with_orientation)
            weights.update(
                {k: torch.from_numpy(a.copy()) for k, a in zip(HULL_KEYS, hull, strict=True)}
            )
        with io.atomic_path(directory / "weights.safetensors", ".safetensors") as tmp:
            save_file(weights, str(tmp))
        io.write_json(
            {
                "vocabulary": self.vocab_.to_json(),
                "network": self.net_.cfg.to_json(),
                # the epochs' clock stays in the checkpoint and DVCLive: a run's record, not
                # the model's, so the same params save the same bytes
                "history": [{k: v for k, v in h.items() if k != "time_s"} for h in self.history_],
            },
            directory / "model.json",
        )

    def _load_state(self, directory: Path) -> None:
        meta = io.read_json(directory / "model.json")
        self.vocab_ = Vocabulary.from_json(meta["vocabulary"])
        self.net_ = TPTransformerNet(NetworkConfig(**meta["network"]))
        weights = load_file(str(directory / "weights.safetensors"))
        self.prior_ = weights.pop(PRIOR_KEY, None)
        hull = [weights.pop(k, None) for k in HULL_KEYS]
        self.hull_ = None
        if all(a is not None for a in hull):
            self.hull_ = DemoHull(*(a.numpy() for a in hull if a is not None))
        elif self.config.hull_projection is not None:
            raise ValueError(
                f"{directory / 'weights.safetensors'}: the config has hull_projection, expected "
                f"the arrays {list(HULL_KEYS)} beside the weights, got none or some of them"
            )
        self.net_.load_state_dict(weights)
        self.net_.eval()
        self.history_ = meta["history"]
        self._inference_cache = {}
