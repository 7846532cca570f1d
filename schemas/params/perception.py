"""Params sections `triangulate` and `fit_poses` (the perception stages)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from schemas.params.base import ParamsSection


class TriangulateParams(ParamsSection):
    """DLC likelihood cut-off and the per-point geometric checks (formats.md §3)."""

    # likelihood below it is missing (DLC 2D default 0.6; the lab used 0.1)
    pcutoff: float = Field(default=0.6, ge=0, le=1)
    max_epipolar_px: float = Field(default=12.0, gt=0)
    max_reproj_px: float = Field(default=10.0, gt=0)
    min_depth_mm: float = Field(default=300.0, gt=0)
    max_depth_mm: float = Field(default=3000.0, gt=0)
    # which of one scorer's DLC outputs to read when a view has both the raw `….csv` and
    # `filterpredictions`' `…_filtered.csv` (the lab reads the filtered ones, formats.md §1.1)
    dlc_output: Literal["filtered", "unfiltered"] = "filtered"
    # accept left/right files whose frame counts differ by more than 1 (common frames kept)
    allow_truncate: bool = False
    # temporal continuity (formats.md §3): a point farther than this from the line between its
    # keypoint's previous and next accepted points, each within continuity_frames frames, is
    # rejected; null turns the check off. A hand at 1 m/s moves 80 mm a frame at 12.5 Hz, but
    # steadily: a stop that abrupt bends the line by ~40 mm, a wrong match by 100 mm or more.
    max_jump_mm: float | None = Field(default=60.0, gt=0)
    continuity_frames: int = Field(default=3, ge=1)

    @model_validator(mode="after")
    def _depth_order(self) -> TriangulateParams:
        if self.min_depth_mm >= self.max_depth_mm:
            raise ValueError(
                f"min_depth_mm ({self.min_depth_mm}) must be < max_depth_mm ({self.max_depth_mm})"
            )
        return self


class FitPosesParams(ParamsSection):
    """Template fitting, initial-pose aggregation and gripper gap handling."""

    # camera frames per second (frame i ↔ t = i / rate_hz)
    rate_hz: float = Field(default=12.5, gt=0)
    # which tracker pose is camera frame i: "rows" (row k is frame k), "timestamps" (the rows
    # resampled at t_0 + i / rate_hz by their timestamps, t_0 the first row's), "auto"
    # (timestamps when a row lies more than clock_tolerance_frames from k / rate_hz)
    tracker_clock: Literal["auto", "rows", "timestamps"] = "auto"
    clock_tolerance_frames: float = Field(default=0.5, gt=0)
    # σ2/σ1 of the visible template subset below which a frame's fit is degenerate
    min_collinearity_ratio: float = Field(default=0.05, gt=0, lt=1)
    # leave-one-out: a marker whose removal cuts the RMS by more than this fraction is an outlier
    loo_rms_drop: float = Field(default=0.5, gt=0, lt=1)
    # ... tried only on fits with RMS above this (noise-free fits are not "improved")
    loo_min_rms_mm: float = Field(default=1.0, ge=0)
    # a frame whose fit RMS exceeds this is rejected (≈12 mm is normal at 1 m, formats.md §7)
    max_fit_rms_mm: float = Field(default=30.0, gt=0)
    # the object's initial pose uses frames before the gripper tip first comes this close
    reach_mm: float = Field(default=150.0, gt=0)
    # fewest frames for an initial pose; if the gripper arrives sooner, the first ones are used
    min_frames: int = Field(default=3, ge=1)
    # per-frame poses farther than this many robust sigmas (1.4826·MAD) from the median are dropped
    outlier_mad: float = Field(default=3.0, gt=0)
    # tracker gaps up to this many frames are interpolated silently; longer ones flag the demo
    max_gap_frames: int = Field(default=12, ge=0)
    # gap filling of the tip position: cubic spline through the valid rows, or straight chords
    gap_position: Literal["cubic", "linear"] = "cubic"
