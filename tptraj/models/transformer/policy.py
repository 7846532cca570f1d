"""TPTransformer: the TrajectoryModel around the network — tensors from DemoSets, the ADE
loss, the training loop (early stopping, checkpoints, resume, DVCLive, progress bar) and
batched inference. Everything here works in normalised units; the base class converts.

Position-only data: a demo whose `index.has_orientation` is false contributes only
‖Δp‖ to the loss (its quaternion term of eq. 3.8 is dropped) and its predicted quaternion
is written as the identity (the artifact convention for "unknown"); objects whose
`scenes.has_orientation` is false enter with a zero quaternion slot (configuration.py).
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch
from safetensors.torch import load_file, save_file
from tqdm import tqdm

from schemas.params.transformer import TransformerParams
from tptraj import io
from tptraj.data import POSE, DemoSet
from tptraj.models.protocol import TrajectoryModel, register
from tptraj.models.transformer.configuration import (
    GRIPPER,
    POSE_WIDTH,
    NetworkConfig,
    Vocabulary,
)
from tptraj.models.transformer.modeling import TPTransformerNet

PREDICT_CHUNK = 4096  # demos per forward pass at inference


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
        )


def vocabulary_of(train: DemoSet) -> Vocabulary:
    assert train.trajectories is not None
    t = train.trajectories.sort_values(["demo_id", "step"])
    dt = np.diff(t["t"].to_numpy(np.float64))
    dt = dt[dt > 0]
    rate = 1.0 / float(np.median(dt)) if len(dt) else 12.5
    return Vocabulary.from_data(
        list(train.scenes["object_type"].unique()),
        list(train.index["task"].unique()),
        int(train.index["n_steps"].max()),
        rate,
    )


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
    width = vocab.token_width
    n_obj = int(slot.max()) + 1 if len(slot) else 1
    objects = np.zeros((n, n_obj, width), np.float32)
    mask = np.zeros((n, n_obj), bool)
    objects[demo_row, slot, :3] = scenes[["x", "y", "z"]].to_numpy(np.float64)
    known = scenes["has_orientation"].to_numpy(bool)[:, None]
    objects[demo_row, slot, 3:7] = scenes[["qx", "qy", "qz", "qw"]].to_numpy(np.float64) * known
    types = [
        vocab.type_column(o, f"scenes: demo {d!r}, individual {ind!r}")
        for d, ind, o in zip(
            scenes["demo_id"], scenes["individual"], scenes["object_type"], strict=True
        )
    ]
    objects[demo_row, slot, np.asarray(types, np.int64)] = 1.0
    objects[demo_row, slot, task_col[demo_row]] = 1.0
    mask[demo_row, slot] = True
    empty = np.flatnonzero(~mask.any(axis=1))
    if len(empty):
        raise ValueError(f"scenes: demo {index['demo_id'][empty[0]]!r} has no objects")

    steps = index["n_steps"].to_numpy(np.int64)
    t_max = int(steps.max())
    queries = np.zeros((n, t_max, width), np.float32)
    queries[:, :, POSE_WIDTH + vocab.object_types.index(GRIPPER)] = 1.0
    queries[np.arange(n)[:, None], np.arange(t_max)[None, :], task_col[:, None]] = 1.0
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
        torch.from_numpy(queries),
        torch.from_numpy(step_mask),
        torch.from_numpy(index["has_orientation"].to_numpy(bool, copy=True)),
        targets,
    )


# --- loss and metrics --------------------------------------------------------------------


def ade_per_demo(
    pred: torch.Tensor, target: torch.Tensor, step_mask: torch.Tensor, orientation: torch.Tensor
) -> torch.Tensor:
    """Thesis eq. 3.8 per demo over its valid steps: mean_t sqrt(‖Δp‖² + ‖Δq‖²).

    pred, target (B, T, 7); step_mask (B, T); orientation (B,) — False drops the ‖Δq‖² term.
    Returns (B,). The 1e-12 keeps the gradient finite where a step is matched exactly.
    """
    dp2 = ((pred[..., :3] - target[..., :3]) ** 2).sum(-1)  # (B, T)
    dq2 = ((pred[..., 3:] - target[..., 3:]) ** 2).sum(-1) * orientation[:, None]  # (B, T)
    err = torch.sqrt(dp2 + dq2 + 1e-12) * step_mask  # (B, T)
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
    best_score: float = math.inf
    best_epoch: int = 0
    bad_epochs: int = 0
    elapsed_s: float = 0.0
    history: list[dict[str, float | None]] = field(default_factory=list)


def _code_version() -> str:
    """Hash of the transformer's own source: a checkpoint made by other code is not resumed
    (a changed model or training loop with an unchanged config must train afresh)."""
    import inspect

    from tptraj.models.transformer import configuration, modeling

    h = hashlib.sha256(torch.__version__.encode())
    for module in (configuration, modeling, inspect.getmodule(_code_version)):
        h.update(inspect.getsource(module).encode())  # type: ignore[arg-type]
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
    best: dict[str, torch.Tensor],
    opt: torch.optim.Optimizer,
    shuffle: torch.Generator,
    state: TrainState,
    run_id: str,
) -> None:
    """One atomic safetensors file: weights, best weights, Adam moments, RNG states; the
    scalar state and optimizer hyperparameters as JSON in its metadata (no pickle)."""
    tensors = {f"model.{k}": v.detach().clone() for k, v in net.state_dict().items()}
    tensors |= {f"best.{k}": v.clone() for k, v in best.items()}
    opt_state = opt.state_dict()
    for i, slots in opt_state["state"].items():
        for name, value in slots.items():
            tensors[f"opt.{i}.{name}"] = torch.as_tensor(value).clone()
    tensors["rng.torch"] = torch.get_rng_state()
    tensors["rng.shuffle"] = shuffle.get_state()
    meta = {
        "run_id": run_id,
        "state": json.dumps(state.__dict__),
        "param_groups": json.dumps(opt_state["param_groups"]),
    }
    with io.atomic_path(path, ".safetensors") as tmp:
        save_file(tensors, str(tmp), metadata=meta)


def load_checkpoint(
    path: Path, net: TPTransformerNet, opt: torch.optim.Optimizer, shuffle: torch.Generator
) -> tuple[TrainState, dict[str, torch.Tensor]]:
    from safetensors import safe_open

    with safe_open(str(path), framework="pt") as f:
        meta = f.metadata()
    tensors = load_file(str(path))
    net.load_state_dict({k[6:]: v for k, v in tensors.items() if k.startswith("model.")})
    best = {k[5:]: v for k, v in tensors.items() if k.startswith("best.")}
    slots: dict[int, dict[str, torch.Tensor]] = {}
    for key, value in tensors.items():
        if key.startswith("opt."):
            _, i, name = key.split(".", 2)
            slots.setdefault(int(i), {})[name] = value
    opt.load_state_dict({"state": slots, "param_groups": json.loads(meta["param_groups"])})
    torch.set_rng_state(tensors["rng.torch"])
    shuffle.set_state(tensors["rng.shuffle"])
    return TrainState(**json.loads(meta["state"])), best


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

    def _fit(self, train: DemoSet, val: DemoSet | None, rng: np.random.Generator) -> None:
        p, ctx = self.config, self.fit_context
        vocab = vocabulary_of(train)
        cfg = NetworkConfig.from_params(p, vocab)
        data = encode(train, vocab)
        val_data = encode(val, vocab) if val is not None and len(val) else None
        if val_data is not None and val_data.targets is None:
            raise ValueError(f"{self.name}.fit: the validation set has no trajectories")
        seed = int(rng.integers(2**62))
        assert data.targets is not None and self.stats_ is not None
        run_id = fingerprint(
            CODE_VERSION,
            p.model_dump(mode="json"),
            vocab.to_json(),
            seed,
            data.objects,
            data.targets,
            *(() if val_data is None else (val_data.objects, val_data.targets)),
        )
        scale = self.stats_.scale
        with torch.random.fork_rng(devices=[]):  # our seeds never leak into global state
            torch.manual_seed(seed)
            net = TPTransformerNet(cfg)
            opt_class = torch.optim.AdamW if p.weight_decay > 0 else torch.optim.Adam
            opt = opt_class(net.parameters(), lr=p.lr, weight_decay=p.weight_decay)
            shuffle = torch.Generator().manual_seed(seed ^ 0x5EED)
            state = TrainState()
            best = {k: v.detach().clone() for k, v in net.state_dict().items()}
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
                    state, best = load_checkpoint(ckpt, net, opt, shuffle)
            if ctx.live is not None:  # a resumed run redraws its curves from the start
                for row in state.history:
                    self._log(ctx.live, row)
            self._train_loop(net, opt, shuffle, state, best, data, val_data, scale, ckpt, run_id)
            net.load_state_dict(best)
        net.eval()
        self.net_, self.vocab_, self.history_ = net, vocab, state.history

    def _train_loop(
        self,
        net: TPTransformerNet,
        opt: torch.optim.Optimizer,
        shuffle: torch.Generator,
        state: TrainState,
        best: dict[str, torch.Tensor],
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
                b = data.take(idx)
                assert b.targets is not None
                pred = net(b.objects, b.object_mask, b.queries, b.step_mask)
                loss = ade_per_demo(pred, b.targets, b.step_mask, b.orientation).mean()
                opt.zero_grad(set_to_none=True)
                loss.backward()
                if p.grad_clip is not None:
                    torch.nn.utils.clip_grad_norm_(net.parameters(), p.grad_clip)
                opt.step()
                total += float(loss.detach()) * len(idx)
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
                        val_data.objects, val_data.object_mask, val_data.queries, val_data.step_mask
                    )
                ade, row["val_ndq"] = position_metrics(pv, val_data)
                row["val_ade_mm"] = ade * scale
            score = row["val_ade_mm"] if row["val_ade_mm"] is not None else total / n
            assert score is not None
            if score < state.best_score:
                state.best_score, state.best_epoch, state.bad_epochs = score, state.epoch, 0
                best.update({k: v.detach().clone() for k, v in net.state_dict().items()})
            else:
                state.bad_epochs += 1
            state.elapsed_s = time.perf_counter() - started
            row["time_s"] = state.elapsed_s
            state.history.append(row)
            stop = state.bad_epochs >= p.patience or (
                p.time_budget_s is not None and state.elapsed_s >= p.time_budget_s
            )
            if ckpt is not None and (
                state.epoch % p.checkpoint_every == 0 or stop or state.epoch == p.max_epochs
            ):
                save_checkpoint(ckpt, net, best, opt, shuffle, state, run_id)
            if ctx.live is not None:
                self._log(ctx.live, row)
            bar.update(1)
            bar.set_postfix(
                loss=f"{total / n:.4f}",
                val_ade=("-" if row["val_ade_mm"] is None else f"{row['val_ade_mm']:.2f}mm"),
                best=f"{state.best_epoch}",
            )
            if ctx.on_epoch_end is not None:
                ctx.on_epoch_end(state.epoch)
        bar.close()

    @staticmethod
    def _log(live: Any, row: dict[str, float | None]) -> None:
        for key in ("train_loss", "val_ade_mm", "val_ndq", "lr"):
            if row.get(key) is not None:
                live.log_metric(key, row[key])
        live.next_step()

    # --- inference and persistence ---------------------------------------------------------

    def _predict(self, request: DemoSet) -> pd.DataFrame:
        if len(request) <= PREDICT_CHUNK:
            return self._predict_chunk(request)
        frames = []
        for start in range(0, len(request), PREDICT_CHUNK):
            part = request.select(request.demo_ids[start : start + PREDICT_CHUNK])
            frames.append(self._predict_chunk(part))
        return (
            pd.concat(frames, ignore_index=True)
            if frames
            else pd.DataFrame(columns=["demo_id", "step", "t", *POSE])
        )

    def _predict_chunk(self, request: DemoSet) -> pd.DataFrame:
        b = encode(request, self.vocab_)
        self.net_.eval()
        with torch.inference_mode():
            pred = self.net_(b.objects, b.object_mask, b.queries, b.step_mask)
        pred = pred.to(torch.float64).numpy()  # (N, T, 7)
        pred[~b.orientation.numpy(), :, 3:] = (0.0, 0.0, 0.0, 1.0)
        mask = b.step_mask.numpy()
        demo_idx, step = np.nonzero(mask)
        out = pd.DataFrame(pred[demo_idx, step], columns=POSE)
        out.insert(0, "t", step / self.vocab_.rate_hz)
        out.insert(0, "step", step.astype(np.int64))
        out.insert(0, "demo_id", np.asarray(b.demo_ids, dtype=object)[demo_idx])
        return out

    def _save_state(self, directory: Path) -> None:
        weights = {k: v.detach().contiguous() for k, v in self.net_.state_dict().items()}
        with io.atomic_path(directory / "weights.safetensors", ".safetensors") as tmp:
            save_file(weights, str(tmp))
        io.write_json(
            {
                "vocabulary": self.vocab_.to_json(),
                "network": self.net_.cfg.to_json(),
                "history": self.history_,
            },
            directory / "model.json",
        )

    def _load_state(self, directory: Path) -> None:
        meta = io.read_json(directory / "model.json")
        self.vocab_ = Vocabulary.from_json(meta["vocabulary"])
        self.net_ = TPTransformerNet(NetworkConfig(**meta["network"]))
        self.net_.load_state_dict(load_file(str(directory / "weights.safetensors")))
        self.net_.eval()
        self.history_ = meta["history"]
