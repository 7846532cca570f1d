"""Params sections of the preprocessing stages: `filter`, `align`, `normalise`, `augment`."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from schemas.params.base import ParamsSection


class SplitWeights(ParamsSection):
    """Per-task split proportions (the thesis: 30/5/5 of 40 demos); scaled to the kept count."""

    train: int = Field(default=30, ge=1)
    val: int = Field(default=5, ge=0)
    test: int = Field(default=5, ge=0)


class FilterParams(ParamsSection):
    """Outlier filter (thesis §3.3.1) and split assignment."""

    # euclidean: a start/end point is an outlier if its distance to the task's mean exceeds
    # `n_sigma` times the RMS distance; per_axis: if any axis lies beyond `n_sigma` std of the
    # mean on that axis (6 tests per demo: more false alarms on clean demos)
    criterion: Literal["per_axis", "euclidean"] = "euclidean"
    n_sigma: float = Field(default=3.0, gt=0)
    # score each demo against the mean/σ of the other kept demos (self-inclusion caps a lone
    # outlier's z at √(n−1): 3σ is unreachable with ≤ 10 demos per task)
    leave_one_out: bool = True
    # stop removing outliers of a task once fewer demos than this remain (σ is meaningless)
    min_demos: int = Field(default=5, ge=3)
    # σ below this (mm) is clamped, so sub-noise spreads cannot make every point an outlier
    min_sigma_mm: float = Field(default=1.0, gt=0)
    # sanity rule: demos shorter than this many steps are dropped
    min_steps: int = Field(default=10, ge=2)
    split: SplitWeights = SplitWeights()
    seed: int = Field(default=0, ge=0)


class AlignParams(ParamsSection):
    """DTW alignment (thesis §3.3.2): Sakoe–Chiba symmetric P=1, slopes in [½, 2]."""

    # dtw: align every demo to its task's reference; none: pass through data that is already
    # phase-aligned (every demo of a task must then have the same length)
    method: Literal["dtw", "none"] = "dtw"
    # what to do with a demo whose duration ratio to the reference exceeds 2 (no admissible
    # path): drop it (reported) or linearly resample it to the reference length first
    on_ratio: Literal["drop", "resample"] = "drop"
    # where the reference (median-length demo) is chosen: the train split keeps val/test
    # demos from defining the timeline
    reference_from: Literal["train", "all"] = "train"
    # speed the DTW cost compares: per_duration = ‖dp/du‖ with u = t / duration ∈ [0, 1]
    # (mm per demo), so a slower demo of the same motion has the same profile; mm_per_s =
    # raw ‖dp/dt‖, whose amplitude shrinks with the demo's duration and biases the warp
    speed: Literal["per_duration", "mm_per_s"] = "per_duration"


class NormaliseParams(ParamsSection):
    """Isotropic z-score (thesis §3.3.4), fitted on the train split only."""

    # which train positions the mean and scale are fitted on
    fit_on: Literal["trajectories", "trajectories+scenes"] = "trajectories"


class AugmentParams(ParamsSection):
    """Rotation augmentation about the vertical axis (thesis §3.3.3)."""

    method: Literal["none", "rotation"] = "rotation"
    copies: int = Field(default=10, ge=0)
    # angle drawn uniformly in [angle_min_deg, angle_max_deg)
    angle_min_deg: float = Field(default=0.0, ge=-360, le=360)
    angle_max_deg: float = Field(default=360.0, ge=-360, le=360)
    # the vertical axis goes through the gripper at a uniformly drawn step (thesis), or at
    # step 0: the start pose then stays put (setups whose home pose never changes)
    pivot: Literal["random_step", "start"] = "random_step"
    # "rotate": the gripper turns with the scene (thesis). "keep": gripper positions move
    # but its orientation stays as recorded, for setups where the operator holds the tool in
    # a fixed world orientation whatever the objects' yaw (objects still rotate)
    gripper_orientation: Literal["rotate", "keep"] = "rotate"
    # > 0: the gripper's turn ramps up (half a cosine) from 0 at step 0 to the scene's full
    # angle at this fraction of the demo's steps, so every copy starts at its demo's recorded
    # start pose (a home pose that never moves) and then follows the turned scene; 0: the
    # thesis's rigid copy
    start_blend: float = Field(default=0.0, ge=0, le=1)
    seed: int = Field(default=0, ge=0)

    @model_validator(mode="after")
    def _range(self) -> AugmentParams:
        if not self.angle_max_deg > self.angle_min_deg:
            raise ValueError(
                f"augment: expected angle_max_deg > angle_min_deg, got "
                f"[{self.angle_min_deg}, {self.angle_max_deg})"
            )
        return self
