"""Params section `simulate`: the synthetic lab (tasks, motions, cameras, tracker, faults).

Defaults follow formats.md §7 (noise) and the thesis lab (workspace metres from the tracker).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from schemas.params.base import ParamsSection

TaskName = Literal["pick_place", "pour", "shoot"]


class CameraParams(ParamsSection):
    """A ZED-like stereo rig looking down at the table."""

    focal_px: float = Field(default=1400.0, gt=100, le=10000)
    image_width: int = Field(default=1920, ge=320)
    image_height: int = Field(default=1080, ge=240)
    baseline_mm: float = Field(default=120.0, ge=50, le=500)
    # height of the left optical centre above the table surface
    height_mm: float = Field(default=950.0, ge=500, le=1500)
    # tilt of the optical axis away from straight down, toward the demonstrator
    tilt_deg: float = Field(default=8.0, ge=0, le=30)
    k1: float = Field(default=-0.04, ge=-0.5, le=0.5)
    k2: float = Field(default=0.01, ge=-0.5, le=0.5)


class DlcParams(ParamsSection):
    """The 2D detector's error model (formats.md §7)."""

    pixel_noise_px: float = Field(default=2.0, ge=0, le=10)
    noise_rho: float = Field(default=0.6, ge=0, lt=1)
    # 2-state occlusion chain: entry probability per frame, far from / near the gripper
    occlusion_enter: float = Field(default=0.004, ge=0, le=1)
    occlusion_enter_near: float = Field(default=0.03, ge=0, le=1)
    occlusion_mean_run: float = Field(default=17.0, ge=1)
    near_gripper_mm: float = Field(default=110.0, ge=0)
    # fraction of visible entries replaced by an outlier (half of them swaps onto a neighbour)
    outlier_fraction: float = Field(default=0.03, ge=0, le=0.2)
    # among missing entries: written as 0,0,0 / as empty x,y with likelihood 1.0
    placeholder_fraction: float = Field(default=0.1, ge=0, le=1)
    nan_likelihood_one_fraction: float = Field(default=0.05, ge=0, le=1)
    # among missing entries: a low-confidence detection (likelihood 0.1-0.6) with a coordinate
    lowconf_fraction: float = Field(default=0.15, ge=0, le=1)


class NdiParams(ParamsSection):
    """The optical tracker (NDI Polaris) logging the gripper tool."""

    position_noise_mm: float = Field(default=0.15, ge=0, le=5)  # per axis
    orientation_noise_deg: float = Field(default=0.04, ge=0, le=5)  # per axis
    missing_enter: float = Field(default=0.004, ge=0, le=0.2)
    missing_mean_run: float = Field(default=4.0, ge=1)
    sensor_hz: float = Field(default=60.0, gt=0)


class SimulateParams(ParamsSection):
    seed: int = 20260113
    demos_per_task: int = Field(default=40, ge=1, le=2000)
    tasks: tuple[TaskName, ...] = ("pick_place", "pour", "shoot")
    fps: float = Field(default=12.5, gt=0)
    # longest / shortest demo duration of a task (global speed factor range)
    duration_ratio: float = Field(default=1.6, ge=1.0, le=1.9)
    # lognormal sigma of the per-segment timing factors (renormalised to the demo duration)
    segment_jitter: float = Field(default=0.15, ge=0, le=0.5)
    # median demo length scale (1 = the canonical via-point durations)
    duration_scale: float = Field(default=1.0, gt=0.2, le=5)
    tremor_mm: float = Field(default=0.5, ge=0, le=5)
    tremor_deg: float = Field(default=0.2, ge=0, le=5)
    # half-width of the box the start point is drawn from (horizontal; vertical is half)
    start_jitter_mm: float = Field(default=35.0, ge=1, le=200)
    fault_fraction: float = Field(default=0.1, ge=0, le=0.5)
    fault_kinds: tuple[Literal["glitch", "wrong_start"], ...] = ("glitch", "wrong_start")
    # a faulty start/end lies this many clean per-axis standard deviations away (lower bound)
    fault_offset_sigmas: float = Field(default=10.0, ge=5, le=50)
    session_start_unix: int = Field(default=1737000000, ge=0)
    camera: CameraParams = CameraParams()
    dlc: DlcParams = DlcParams()
    ndi: NdiParams = NdiParams()

    @model_validator(mode="after")
    def _check(self) -> SimulateParams:
        if len(set(self.tasks)) != len(self.tasks) or not self.tasks:
            raise ValueError(f"tasks: expected distinct task names, got {list(self.tasks)}")
        if self.fault_fraction > 0 and not self.fault_kinds:
            raise ValueError("fault_kinds: expected at least one kind when fault_fraction > 0")
        return self
