"""Hyperparameters of the classical models (params.yaml `models.<name>`; unknown keys are errors).

Frame-based models share `FrameConfig`. `up_axis` orients paired-object frames (z = up) and
must equal params `scene.up_axis`.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from schemas.params.base import ParamsSection, UpAxis


class FrameConfig(ParamsSection):
    object_frames: bool = True  # one frame per object's initial pose
    paired_frames: bool = False  # origin at object a, x toward object b, z up
    global_frame: bool = False  # the world frame (breaks invariance to moving the scene)
    up_axis: UpAxis = "y"
    # keep the position–quaternion cross-covariance in the product over frames (see
    # tptraj.models.frames.fuse_in_world); off: positions and orientations fused separately
    joint_orientation: bool = False

    @model_validator(mode="after")
    def _some_frame(self) -> FrameConfig:
        if not (self.object_frames or self.paired_frames or self.global_frame):
            raise ValueError(
                "at least one of object_frames, paired_frames, global_frame must be true"
            )
        return self


class TPGMMConfig(FrameConfig):
    # paired frames and the world frame (the lab's fixed home pose) both lowered the
    # validation ADE of TP-GMM and KMP on the synthetic lab (benchmarks/baselines.py)
    paired_frames: bool = True
    global_frame: bool = True
    n_components: int = Field(default=10, ge=1, le=50)
    reg: float = Field(default=1e-3, gt=0)  # diagonal regularisation (MAP prior strength)
    n_iter: int = Field(default=100, ge=1, le=10_000)
    tol: float = Field(default=1e-4, ge=0)  # stop: objective change per sample ≤ tol
    em_steps: int = Field(default=50, ge=2)  # evenly spaced steps per demo used by EM


class KMPConfig(TPGMMConfig):
    lam: float = Field(default=1.0, gt=0)  # λ: mean regularisation (K + λΣ)
    lam_c: float = Field(default=1.0, gt=0)  # λ_c: covariance scale (1: best on val, synthetic lab)
    width: float = Field(default=0.05, gt=0)  # SE kernel length scale on normalised time [0, 1]
    n_ref: int = Field(default=40, ge=2, le=2000)  # reference points sampled from GMR
    jitter: float = Field(default=1e-6, ge=0)  # added to predicted covariances (keeps them SPD)


class TPProMPConfig(FrameConfig):
    paired_frames: bool = True
    global_frame: bool = True
    n_rbf: int = Field(default=12, ge=1, le=200)
    rbf_width: float = Field(default=1.0, gt=0)  # σ of each RBF in units of the centre spacing
    poly_degree: int = Field(default=1, ge=-1, le=5)  # polynomial terms 1, s, … (−1: none)
    n_iter: int = Field(default=30, ge=1, le=10_000)
    prior_scale: float = Field(default=1e-2, gt=0)  # inverse-Wishart Ψ = prior_scale · I
    prior_dof: float = Field(default=2.0, ge=0)  # Σ_w = (Ψ + S) / (N + prior_dof)
    noise_floor: float = Field(default=1e-6, gt=0)  # lower bound of the observation variance σ²


class MeanConfig(ParamsSection):
    """Per-step mean of the task's training demos (no configuration)."""


class RidgeConfig(ParamsSection):
    lambdas: list[float] = Field(
        default_factory=lambda: [1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0], min_length=1
    )
    default_lambda: float = Field(default=1.0, gt=0)  # used when there is no validation split
    # what the gripper's quaternion is regressed on: "positions", the objects' positions with
    # the positions' λ (one regression for the whole pose), or "poses", their positions and
    # orientations (sign-fixed, qw ≥ 0) with its own λ chosen on the validation NDQ: a grasp
    # turns with the object it grasps, which no position tells
    orientation_features: Literal["positions", "poses"] = "poses"

    @model_validator(mode="after")
    def _positive(self) -> RidgeConfig:
        if any(v <= 0 for v in self.lambdas):
            raise ValueError(f"lambdas: expected all > 0, got {self.lambdas}")
        return self


class FrameMeanConfig(FrameConfig):
    paired_frames: bool = True
    global_frame: bool = True  # the world frame as a candidate = the mean baseline
