"""Hyperparameters of the TP-Transformer (`models.tp_transformer` in params.yaml).

Two presets fill every field that is not given explicitly:

- `thesis`: thesis §3.4.4 exactly — d_model 32, 8 heads, 3 encoder + 3 decoder layers,
  feed-forward 2048, dropout 0.2, Adam at a constant lr 1e-3, full batch (the thesis trained
  20,000 epochs and converged near 2,500; early stopping with a long patience is ours).
- `default`: the CPU configuration chosen by measurement (benchmarks/transformer.py):
  fewer, wider heads, two layers each side, feed-forward 256, mini-batches of 15,
  lr 2e-3 with a linear warm-up and a cosine decay.

Explicit keys override the preset (`{preset: thesis, max_epochs: 3000}`); the saved model
config lists every value, so a model never depends on preset defaults changing later.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field, model_validator

from schemas.params.base import ParamsSection

Preset = Literal["thesis", "default"]

PRESETS: dict[str, dict[str, Any]] = {
    "thesis": {
        "d_model": 32,
        "n_heads": 8,
        "n_encoder_layers": 3,
        "n_decoder_layers": 3,
        "d_ff": 2048,
        "dropout": 0.2,
        "causal": False,
        "lr": 1e-3,
        "lr_schedule": "constant",
        "warmup_epochs": 0,
        "min_lr_ratio": 1.0,
        "weight_decay": 0.0,
        "grad_clip": None,
        "batch_size": None,
        "max_epochs": 20000,
        "patience": 1000,
        "checkpoint_every": 10,
        "output": "pose",
    },
    "default": {
        "d_model": 64,
        "n_heads": 4,
        "n_encoder_layers": 2,
        "n_decoder_layers": 2,
        "d_ff": 256,
        "dropout": 0.1,
        "causal": False,
        "lr": 2e-3,
        "lr_schedule": "cosine",
        "warmup_epochs": 10,
        "min_lr_ratio": 0.05,
        "weight_decay": 0.0,
        "grad_clip": 1.0,
        "batch_size": 15,
        "max_epochs": 400,
        "patience": 100,
        "checkpoint_every": 10,
        "output": "pose",
    },
}


_D = PRESETS["default"]  # field defaults = the default preset (the validator fills presets)


class HullProjection(ParamsSection):
    """`hull_projection` of a TP-Transformer: each prediction is moved toward the affine hull
    of its task's recorded training trajectories (tptraj/models/hull.py), keeping `residual`
    times its part outside the hull (1: unchanged, 0: the nearest hull point). For
    phase-aligned demos whose new scenes are laid out like the recorded ones. Unless
    `select_epoch`, it changes inference only (the network, its training and its checkpoints
    are the same, so changing the residuals reuses a finished training)."""

    position_residual: float = Field(default=0.0, ge=0, le=1)
    orientation_residual: float = Field(default=0.0, ge=0, le=1)
    # None: positions and quaternions projected onto their own hulls apart. w: the pose at
    # once, onto the joint hull of the positions and w-scaled quaternions (normalised units):
    # one set of demo weights per prediction for both, so the positions help choose the
    # orientation and the orientation the positions
    quaternion_weight: float | None = Field(default=None, gt=0)
    # True: the best epoch is the one whose *projected* validation prediction scores best
    # (what is predicted is what is selected); the projection is then part of the training
    select_epoch: bool = False
    # > 1: the demo weights may change along the trajectory, over this many overlapping
    # triangular time windows (tptraj/models/hull.py); 1: one set for the whole trajectory
    windows: int = Field(default=1, ge=1)


class Distillation(ParamsSection):
    """`distill` of a TP-Transformer: the positions of its training targets are pulled toward
    a teacher's path, (1 − weight)·recorded + weight·teacher, the quaternions kept
    (tptraj/models/distill.py). The teacher is `ridge_select` with its default λ grid (objects
    and λ chosen on the validation demos), cross-fitted: a recorded demo's teacher path is that
    ridge refitted without the demo; a rotated copy's is its demo's path moved by the copy's
    rigid motion (rigid copies only: no `start_blend`). For a member of an ensemble: the
    distilled network errs more like the ridge, less like its plain siblings."""

    teacher: Literal["ridge_select"] = "ridge_select"
    weight: float = Field(gt=0, le=1)


class TransformerParams(ParamsSection):
    """Architecture (thesis §3.4) and training loop of one TP-Transformer."""

    preset: Preset = "default"
    # --- architecture ---
    d_model: int = Field(default=int(_D["d_model"]), ge=2)
    n_heads: int = Field(default=int(_D["n_heads"]), ge=1)
    n_encoder_layers: int = Field(default=int(_D["n_encoder_layers"]), ge=1)
    n_decoder_layers: int = Field(default=int(_D["n_decoder_layers"]), ge=1)
    d_ff: int = Field(default=int(_D["d_ff"]), ge=1)
    dropout: float = Field(default=float(_D["dropout"]), ge=0, lt=1)
    # dropout on the attention weights; None: `dropout` (as torch.nn.Transformer). With 0,
    # training calls scaled_dot_product_attention as inference does
    attention_dropout: float | None = Field(default=None, ge=0, lt=1)
    # False: every step attends to every step (the thesis decodes all steps at once)
    causal: bool = bool(_D["causal"])
    # the decoder gets one token per `decoder_stride` steps and the steps between are
    # interpolated linearly (1: one token per step, the thesis): ~s times less decoder work
    # for trajectories sampled faster than they change
    decoder_stride: int = Field(default=1, ge=1)
    # how an object token carries its orientation: "quaternion" (thesis eq. 3.5) or "matrix"
    # (its 9 rotation-matrix entries: continuous where a quaternion flips sign, e.g. near 180°)
    # or "quaternion_positive_w" (the sign with qw ≥ 0: q and −q give one token) or
    # "quaternion_aligned" (the sign nearer the sign-free mean rotation of that task's objects
    # of that type in the recorded training scenes; a rotated copy keeps its demo's sign)
    object_rotation: Literal[
        "quaternion", "matrix", "quaternion_positive_w", "quaternion_aligned"
    ] = "quaternion"
    # "pose": the head outputs the pose (thesis). "offset_from_mean": the head's output is
    # added to the per-task, per-step mean pose of the training trajectories (quaternion
    # renormalised) and starts at zero, so training starts from the mean baseline and the
    # network learns how the scene moves the trajectory away from it
    output: Literal["pose", "offset_from_mean"] = "pose"
    # None: the network's prediction as it is
    hull_projection: HullProjection | None = None
    # object types whose orientation this network does not see: their tokens carry a zero
    # orientation, as an unknown one does (the other models still get it). A member of an
    # ensemble that sees less errs elsewhere than one that sees everything
    hidden_orientation_types: list[str] = Field(default_factory=list)
    # None: the network trains on the recorded (and augmented) trajectories as they are
    distill: Distillation | None = None
    # --- optimisation (Adam; AdamW when weight_decay > 0) ---
    # weight w of the quaternion term in the loss, sqrt(‖Δp‖² + w²‖Δq‖²) with Δp in normalised
    # units: 1 is thesis eq. 3.8; larger values stop positions (≈ 0.1 per 10 mm at a 100 mm
    # scale) from drowning orientation errors of a few degrees (≈ 0.03)
    orientation_weight: float = Field(default=1.0, gt=0)
    # "joint": eq. 3.8's one root over both terms; "separate": ‖Δp‖ + w‖Δq‖, so orientation
    # keeps its full gradient where the position error is much larger
    orientation_loss: Literal["joint", "separate"] = "joint"
    lr: float = Field(default=float(_D["lr"]), gt=0)
    lr_schedule: Literal["constant", "cosine"] = "cosine"
    warmup_epochs: int = Field(default=int(_D["warmup_epochs"]), ge=0)
    # cosine decays to lr * min_lr_ratio at max_epochs
    min_lr_ratio: float = Field(default=float(_D["min_lr_ratio"]), gt=0, le=1)
    weight_decay: float = Field(default=float(_D["weight_decay"]), ge=0)
    grad_clip: float | None = Field(default=float(_D["grad_clip"]), gt=0)
    # None: the whole training set in one batch
    batch_size: int | None = Field(default=int(_D["batch_size"]), ge=1)
    max_epochs: int = Field(default=int(_D["max_epochs"]), ge=1)
    # stop when validation ADE has not improved for this many epochs (the best weights are kept)
    patience: int = Field(default=int(_D["patience"]), ge=1)
    # the network keeps the mean of the weights of the k epochs with the best validation score
    # (1: the best epoch's). Picking one epoch on a few validation demos picks their noise too;
    # the late epochs of a cosine schedule lie close enough together for their mean to work
    average_best_epochs: int = Field(default=1, ge=1)
    checkpoint_every: int = Field(default=int(_D["checkpoint_every"]), ge=1)
    # wall-clock cap for benchmarks; None in the pipeline (a time limit is not reproducible)
    time_budget_s: float | None = Field(default=None, gt=0)

    @model_validator(mode="before")
    @classmethod
    def _fill_from_preset(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data
        preset = data.get("preset", "default")
        if preset not in PRESETS:
            return data  # the Literal check reports it with the allowed values
        return {**PRESETS[preset], **data, "preset": preset}

    @model_validator(mode="after")
    def _check_heads(self) -> TransformerParams:
        if self.d_model % self.n_heads:
            raise ValueError(
                f"d_model ({self.d_model}) must be divisible by n_heads ({self.n_heads})"
            )
        if self.d_model % 2:
            raise ValueError(
                f"d_model must be even for the sinusoidal encoding, got {self.d_model}"
            )
        return self


class TransformerEnsembleParams(ParamsSection):
    """`models.tp_transformer_ensemble`: `members` TP-Transformers, each with its own training
    seed (a deep ensemble); the prediction is their mean."""

    members: int = Field(default=3, ge=2)
    model: TransformerParams = TransformerParams()
    # member k's configuration is `model` with member_overrides[k]'s keys replaced (members
    # past the list: `model` as it is), e.g. [{}, {hidden_orientation_types: [bolt, nut]}]
    member_overrides: list[dict[str, Any]] = Field(default_factory=list)
    # members that train at once, each in its own thread with one torch intra-op thread (the
    # process's count is restored afterwards). Small networks use a second intra-op thread
    # poorly: on 2 cores three benchmark members train at once in the time that two take one
    # after the other with 2 threads each. A member's weights depend on the intra-op thread
    # count it trains with (1 when this is > 1, else `train.threads`), not on this number
    parallel_members: int = Field(default=1, ge=1)
    # candidates for every member's `hull_projection.position_residual`, chosen after the
    # members train by the ensemble's validation ADE (the protocol's: per-task means, then
    # their mean; the first candidate on ties). The residual that suits a hull of K demos
    # falls with K (benchmarks/assembly/EXPERIMENTS.md ⁵⁸); the members' epochs are still
    # chosen with their configured residual, so a choice never retrains them. Empty: the
    # configured residuals stay
    choose_position_residual: list[Annotated[float, Field(ge=0, le=1)]] = Field(
        default_factory=list
    )

    @model_validator(mode="after")
    def _check_overrides(self) -> TransformerEnsembleParams:
        if len(self.member_overrides) > self.members:
            raise ValueError(
                f"member_overrides: expected at most `members` ({self.members}) entries, "
                f"got {len(self.member_overrides)}"
            )
        for k in range(len(self.member_overrides)):
            self.member_params(k)  # a bad key or value fails here, not mid-training
        candidates = self.choose_position_residual
        if len(set(candidates)) != len(candidates):
            raise ValueError(
                f"choose_position_residual: expected distinct values, got {candidates}"
            )
        if candidates:
            unprojected = [
                k for k in range(self.members) if self.member_params(k).hull_projection is None
            ]
            if unprojected:
                raise ValueError(
                    "choose_position_residual: expected every member to have a "
                    f"hull_projection, members {unprojected} have none"
                )
        return self

    def member_params(self, k: int) -> TransformerParams:
        """Member k's TP-Transformer configuration."""
        return member_config(self.model, self.member_overrides, k)


def member_config(
    model: TransformerParams, member_overrides: list[dict[str, Any]], k: int
) -> TransformerParams:
    """`model` with member_overrides[k]'s keys replaced (`model` itself past the list)."""
    if k >= len(member_overrides):
        return model
    try:
        return TransformerParams.model_validate({**model.model_dump(), **member_overrides[k]})
    except ValueError as err:
        raise ValueError(f"member_overrides[{k}]: {err}") from err
