"""JSON reports of the perception stages: reports/triangulate.json and reports/perception.json.

`perception.json`'s `flagged` list (demo_id + reason + detail) is what the filter stage drops;
`dropped` lists demos that could not be written at all (no tracker pose, an object never fitted).
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field

from schemas.contract import JsonRecord


class PointCounts(JsonRecord):
    """Keypoints per (frame, individual, bodypart) by outcome (tptraj.perception.triangulate)."""

    ok: int = Field(ge=0)
    missing_left: int = Field(ge=0)
    missing_right: int = Field(ge=0)
    missing_both: int = Field(ge=0)
    epipolar: int = Field(ge=0)
    cheirality: int = Field(ge=0)
    depth_range: int = Field(ge=0)
    reprojection: int = Field(ge=0)
    continuity: int = Field(ge=0)


class NormalisedCounts(JsonRecord):
    """DLC entries turned into missing, by quirk (tptraj.perception.dlc)."""

    nan_xy: int = Field(ge=0)
    nan_xy_likelihood_ge_cutoff: int = Field(ge=0)
    zero_triplet: int = Field(ge=0)
    nan_likelihood: int = Field(ge=0)
    below_cutoff: int = Field(ge=0)


class TriangulateDemo(JsonRecord):
    frames: int = Field(ge=0)
    frames_truncated: int = Field(ge=0)
    # the DLC file read for each view (dlc.find_dlc_file)
    files: dict[Literal["left", "right"], str]
    points: PointCounts
    points_by_individual: dict[str, PointCounts]
    normalised_missing: dict[str, NormalisedCounts]
    reproj_px_median: float | None = Field(default=None, ge=0)
    # instance -> the DLC individuals whose detections are its candidates (session.individual_pools)
    pooled_individuals: dict[str, list[str]] = Field(default_factory=dict)


class TriangulateReport(JsonRecord):
    demos: dict[str, TriangulateDemo]
    totals: PointCounts
    params: dict[str, Any]
    # folders of recordings that demos.csv does not list, so not read; the key is written
    # only when there is one
    unlisted_folders: list[str] = Field(default_factory=list)


class FrameRejections(JsonRecord):
    too_few_markers: int = Field(ge=0)
    degenerate: int = Field(ge=0)
    high_rms: int = Field(ge=0)
    pose_outlier: int = Field(default=0, ge=0)


class ObjectReport(JsonRecord):
    frames_total: int = Field(ge=0)
    frames_fitted: int = Field(ge=0)
    rejections: FrameRejections
    loo_markers_dropped: int = Field(default=0, ge=0)
    reach_frame: int | None = None
    reached_before_min_frames: bool = False
    frames_used: int = Field(default=0, ge=0)
    first_frame: int | None = None
    last_frame: int | None = None
    rms_mm_median: float | None = Field(default=None, ge=0)
    worst_marker_mm_median: float | None = Field(default=None, ge=0)
    position_spread_mm: float | None = Field(default=None, ge=0)


class Gap(JsonRecord):
    start: int = Field(ge=0)
    length: int = Field(ge=1)


class TrackerClock(JsonRecord):
    """How tracker rows became camera frames (tptraj.perception.poses.tracker_clock)."""

    clock: Literal["rows", "timestamps"]
    file_rows: int = Field(ge=0)
    frames: int = Field(ge=0)
    # largest |time_k − time_0 − k / rate_hz| over the rows (None: the file has no timestamps)
    max_row_offset_s: float | None = Field(default=None, ge=0)


class GripperReport(JsonRecord):
    # rows, valid_rows and high_error_rows count the tracker file's rows, the gaps count camera
    # frames (the same where clock.clock is "rows")
    rows: int = Field(ge=0)
    clock: TrackerClock | None = None
    # camera frames with triangulated markers after the tracker's last frame (not used)
    camera_frames_beyond: int = Field(default=0, ge=0)
    valid_rows: int = Field(ge=0)
    high_error_rows: int = Field(ge=0)
    gaps: int = Field(default=0, ge=0)
    gap_rows: int = Field(default=0, ge=0)
    longest_gap: int = Field(default=0, ge=0)
    long_gaps: list[Gap] = Field(default_factory=list)


class DemoReport(JsonRecord):
    objects: dict[str, ObjectReport]
    gripper: GripperReport
    unused_individuals: list[str] = Field(default_factory=list)


class DemoIssue(JsonRecord):
    demo_id: str
    reason: str
    detail: str = ""


class PerceptionReport(JsonRecord):
    demos: dict[str, DemoReport]
    flagged: list[DemoIssue]
    dropped: list[DemoIssue]
    n_demos: int = Field(ge=0)
    n_written: int = Field(ge=0)
    gripper_gaps: dict[str, float]
    params: dict[str, Any]
