"""Template fitting, initial object poses and gripper trajectories (formats.md §5, thesis §3.2.3).

Per frame and object instance the visible triangulated markers are fitted rigidly to the
object's template (`tptraj.geometry.rigid_fit_batch`, vectorised over frames), with a
leave-one-out rejection of one outlier marker. Poses go camera → world through T_world_cam.

**Initial pose rule.** The initial pose (the task parameter) aggregates the frames *before the
gripper reaches the object*: the frames before the first frame whose gripper-tip position lies
within `reach_mm` of that frame's fitted object position (if that leaves fewer than
`min_frames` accepted fits, the first `min_frames` accepted fits are used and the fact is
reported). Per-frame fits that are degenerate, have RMS > `max_fit_rms_mm`, or lie more than
`outlier_mad` robust sigmas from the median (position, or rotation angle to the quaternion
mean) are dropped; the pose is the component-wise median position and the quaternion mean of
the remaining fits.

**Gripper.** Tracker tool pose × T_tool_tip per camera frame. Which tracker pose belongs to
camera frame i (at i / rate_hz s, formats.md conventions) is `tracker_clock`'s call: row k is
frame k when the tracker was logged once per frame, otherwise the rows are resampled at the
frames' times by their timestamps (`resample_poses`). Gaps are filled (cubic spline or linear
tip position, slerp rotation; held constant before the first / after the last valid row); a
gap longer than `max_gap_frames` flags the demo.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from scipy.interpolate import CubicSpline

from tptraj.geometry import (
    FloatArray,
    matrix_to_pose,
    pose_to_matrix,
    quat_angle,
    quat_continuous,
    quat_mean,
    quat_multiply,
    quat_rotate,
    quat_slerp,
    rigid_fit_batch,
)

MAD_TO_SIGMA = 1.4826
# Unix seconds in float64 resolve ~0.24 µs: times closer than this are one instant
CLOCK_EPS_S = 1e-6
# robust-sigma floors: below these a spread is noise-free and rejection would cut good frames
MIN_SIGMA_MM = 0.5
MIN_SIGMA_RAD = np.deg2rad(0.5)


@dataclass(frozen=True)
class FitConfig:
    min_ratio: float
    loo_rms_drop: float
    loo_min_rms_mm: float
    max_fit_rms_mm: float


@dataclass(frozen=True)
class FrameFits:
    """Per-frame fits of one instance. frames: (F,); q, t: (F, 4), (F, 3) camera frame;
    rms, worst: (F,) mm (NaN unless ok); n_used: (F,); ok: (F,); reason: (F,) rejection reason
    ('' when ok); dropped_marker: (F,) index of a leave-one-out outlier or -1."""

    frames: np.ndarray
    q: FloatArray
    t: FloatArray
    rms: FloatArray
    worst: FloatArray
    n_used: np.ndarray
    ok: np.ndarray
    reason: np.ndarray
    dropped_marker: np.ndarray


def _rms(residuals: FloatArray) -> FloatArray:
    """RMS over the last axis ignoring NaN (masked markers); NaN where nothing is left."""
    seen = ~np.isnan(residuals)
    n = seen.sum(axis=-1)
    total = np.where(seen, residuals, 0.0) ** 2
    return np.where(n > 0, np.sqrt(total.sum(axis=-1) / np.maximum(n, 1)), np.nan)


def fit_frames(
    template: FloatArray, observed: FloatArray, mask: np.ndarray, frames: np.ndarray, cfg: FitConfig
) -> FrameFits:
    """Fit template (M, 3) to observed (F, M, 3) with visibility mask (F, M) frame by frame."""
    n_f, n_m = mask.shape
    q, t, res, ok = rigid_fit_batch(template, observed, mask, cfg.min_ratio)
    n_vis = mask.sum(axis=1)
    rms = np.where(ok, _rms(res), np.nan)
    dropped = np.full(n_f, -1)
    # leave-one-out over frames with ≥ 4 markers: one batched fit per (frame, left-out marker)
    cand = np.flatnonzero(ok & (n_vis >= 4) & (rms > cfg.loo_min_rms_mm))
    if len(cand):
        loo_mask = np.repeat(mask[cand][:, None, :], n_m, axis=1) & ~np.eye(n_m, dtype=bool)
        flat_mask = loo_mask.reshape(-1, n_m)
        flat_obs = np.repeat(observed[cand], n_m, axis=0)
        lq, lt, lres, lok = rigid_fit_batch(template, flat_obs, flat_mask, cfg.min_ratio)
        lrms = np.where(lok & mask[cand].reshape(-1), _rms(lres), np.inf)
        lrms = np.nan_to_num(lrms.reshape(len(cand), n_m), nan=np.inf)
        j = lrms.argmin(axis=1)
        best = lrms[np.arange(len(cand)), j]
        hit = best < (1 - cfg.loo_rms_drop) * rms[cand]
        rows = cand[hit]
        sel = np.arange(len(cand))[hit] * n_m + j[hit]
        q[rows], t[rows], rms[rows] = lq[sel], lt[sel], best[hit]
        res[rows] = lres[sel]
        dropped[rows] = j[hit]
    n_used = n_vis - (dropped >= 0)
    worst = np.where(
        ok, np.max(np.where(np.isnan(res), -np.inf, res), axis=1, initial=-np.inf), np.nan
    )
    reason = np.full(n_f, "", dtype=object)
    reason[n_vis < 3] = "too_few_markers"
    reason[(n_vis >= 3) & ~ok] = "degenerate"
    high = ok & (rms > cfg.max_fit_rms_mm)
    reason[high] = "high_rms"
    return FrameFits(frames, q, t, rms, worst, n_used, ok & ~high, reason, dropped)


def fill_gaps(
    p: FloatArray, q: FloatArray, valid: np.ndarray, max_gap: int, position: str = "cubic"
) -> tuple[FloatArray, FloatArray, list[dict[str, int]]]:
    """Poses (N, 3), (N, 4) with every invalid row filled, and the gaps longer than `max_gap`
    rows as {'start', 'length'}.

    Rotation: slerp between the valid neighbours. Position: a cubic spline through the valid
    rows (`position="cubic"`; hand motion is smooth, and over a 1 s drop-out a straight chord
    cuts the curve by several mm) or the straight chord (`"linear"`). Rows before the first /
    after the last valid row hold that pose. Raises if no row is valid.
    """
    n = len(valid)
    idx = np.flatnonzero(valid)
    if len(idx) == 0:
        raise ValueError("fill_gaps: no valid row (expected ≥ 1 valid pose)")
    rows = np.arange(n)
    inside = np.clip(rows, idx[0], idx[-1])
    if position == "cubic" and len(idx) >= 4:
        p_out = CubicSpline(idx, p[idx], axis=0)(inside)
    elif position in ("cubic", "linear"):
        p_out = np.stack([np.interp(rows, idx, p[idx, i]) for i in range(3)], axis=1)
    else:
        raise ValueError(f"fill_gaps: position must be 'cubic' or 'linear', got {position!r}")
    p_out[valid] = p[valid]
    qv = quat_continuous(q[idx])
    nxt = np.clip(np.searchsorted(idx, rows), 0, len(idx) - 1)
    prv = np.clip(nxt - (idx[nxt] > rows), 0, len(idx) - 1)
    span = idx[nxt] - idx[prv]
    frac = np.where(span > 0, (rows - idx[prv]) / np.where(span > 0, span, 1), 0.0)
    q_out = quat_continuous(quat_slerp(qv[prv], qv[nxt], frac))
    edges = np.diff(np.concatenate([[0], (~valid).astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    long = [
        {"start": int(s), "length": int(e - s)}
        for s, e in zip(starts, ends, strict=True)
        if e - s > max_gap
    ]
    return p_out, q_out, long


def tracker_clock(
    time: FloatArray, rate_hz: float, mode: str, tolerance_frames: float, source: str
) -> tuple[FloatArray | None, dict[str, Any]]:
    """The camera frames' times in s since the tracker's first row, or None where row k is
    frame k.

    time: (N,) the tracker rows' timestamps in s (all NaN when the file has none). mode:
    "rows" (row k is frame k), "timestamps" (frame i is at i / rate_hz after the first row, for
    every frame up to the last row; the file must have timestamps) or "auto": "timestamps" when some
    row lies more than `tolerance_frames` frames from k / rate_hz (a tracker logged at its own
    rate: the lab's LabVIEW logs run at 8-20 Hz), else "rows" (logged once per camera frame,
    where resampling would only add the timestamps' jitter). The first row is taken as frame
    0's instant: nothing in the files relates the camera's clock to the tracker's.
    Returns (frame times (M,) or None, a report: the clock used, file rows, frames, the
    largest |time[k] − time[0] − k / rate_hz| in s).
    """
    n = len(time)
    stamped = n > 0 and bool(np.all(np.isfinite(time)))
    offset = None
    if stamped:
        offset = float(np.max(np.abs(time - time[0] - np.arange(n) / rate_hz)))
    if mode == "timestamps" and not stamped:
        raise ValueError(
            f"{source}: params fit_poses.tracker_clock is 'timestamps' but the file has no "
            "timestamp on every row (expected a time column)"
        )
    if mode not in ("rows", "timestamps", "auto"):
        raise ValueError(
            f"tracker_clock: mode must be 'rows', 'timestamps' or 'auto', got {mode!r}"
        )
    use = mode == "timestamps" or (
        mode == "auto" and offset is not None and offset > tolerance_frames / rate_hz
    )
    at = None
    if use:
        n_frames = int(np.floor((time[-1] - time[0] + CLOCK_EPS_S) * rate_hz)) + 1
        at = np.arange(n_frames) / rate_hz
    report = {
        "clock": "timestamps" if use else "rows",
        "file_rows": n,
        "frames": n if at is None else len(at),
        "max_row_offset_s": offset,
    }
    return at, report


def resample_poses(
    time: FloatArray, p: FloatArray, q: FloatArray, valid: np.ndarray, at: FloatArray
) -> tuple[FloatArray, FloatArray, np.ndarray]:
    """Tracker poses at the times `at` (M,) from rows at `time` (N,), non-decreasing, both on
    one clock (relative times keep the precision that Unix seconds lose).

    p: (N, 3), q: (N, 4) scalar-last, valid: (N,). Each time gets the straight line between
    the positions of the two rows around it and the slerp between their rotations, weighted by
    its place between their timestamps; it is invalid (p NaN, q identity) where one of those
    rows is (a time that falls on a row needs only that row) or outside [time[0], time[-1]].
    Returns p (M, 3), q (M, 4), valid (M,).
    """
    n = len(time)
    if n == 1:
        hit = np.isclose(at, time[0], rtol=0.0, atol=CLOCK_EPS_S) & bool(valid[0])
        return (
            np.where(hit[:, None], p[0], np.nan),
            np.where(hit[:, None], q[0], np.array([0.0, 0.0, 0.0, 1.0])),
            hit,
        )
    lo = np.clip(np.searchsorted(time, at, side="right") - 1, 0, n - 2)
    hi = lo + 1
    span = time[hi] - time[lo]
    on_lo, on_hi = at - time[lo] <= CLOCK_EPS_S, time[hi] - at <= CLOCK_EPS_S
    w = np.clip((at - time[lo]) / np.where(span > 0, span, 1.0), 0.0, 1.0)
    w = np.where(on_lo, 0.0, np.where(on_hi, 1.0, w))
    ok = (at >= time[0] - CLOCK_EPS_S) & (at <= time[-1] + CLOCK_EPS_S)
    ok &= (valid[lo] | on_hi) & (valid[hi] | on_lo)
    p0, p1 = np.nan_to_num(p[lo]), np.nan_to_num(p[hi])
    p_out = np.where(ok[:, None], p0 + w[:, None] * (p1 - p0), np.nan)
    q_out = quat_slerp(q[lo], q[hi], w)
    q_out = np.where(ok[:, None], q_out, np.array([0.0, 0.0, 0.0, 1.0]))
    return p_out, q_out, ok


def tip_pose(
    p_tool: FloatArray, q_tool: FloatArray, T_tool_tip: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Tip = tool pose · T_tool_tip. p_tool (N, 3), q_tool (N, 4) -> (N, 3), (N, 4)."""
    p_tt, q_tt = matrix_to_pose(T_tool_tip)
    p = p_tool + quat_rotate(q_tool, np.broadcast_to(p_tt, p_tool.shape))
    q = quat_multiply(q_tool, np.broadcast_to(q_tt, q_tool.shape))
    return p, quat_continuous(q / np.linalg.norm(q, axis=1, keepdims=True))


def _robust_inliers(values: FloatArray, k: float, floor: float) -> np.ndarray:
    """values ≤ median + k · max(1.4826 · MAD, floor) (one-sided: values are distances)."""
    med = float(np.median(values))
    sigma = max(MAD_TO_SIGMA * float(np.median(np.abs(values - med))), floor)
    return values <= med + k * sigma


def robust_keep(pos: FloatArray, quat: FloatArray, k: float) -> np.ndarray:
    """Mask of poses (N, 3), (N, 4) near the median position and near the mean rotation."""
    d = np.linalg.norm(pos - np.median(pos, axis=0), axis=1)
    a = quat_angle(quat, quat_mean(quat))
    return _robust_inliers(d, k, MIN_SIGMA_MM) & _robust_inliers(a, k, MIN_SIGMA_RAD)


@dataclass
class ObjectPose:
    """An initial pose in world coordinates and how it was obtained."""

    p: FloatArray
    q: FloatArray
    report: dict[str, Any] = field(default_factory=dict)


REJECTION_REASONS = ("too_few_markers", "degenerate", "high_rms")


def rejection_counts(fits: FrameFits) -> dict[str, int]:
    """Frames rejected per reason (every reason present, zero or not)."""
    return {r: int(np.sum(fits.reason == r)) for r in REJECTION_REASONS}


def initial_pose(
    fits: FrameFits,
    T_world_cam: FloatArray,
    tip_world: FloatArray,
    reach_mm: float,
    min_frames: int,
    outlier_mad: float,
) -> ObjectPose | None:
    """The object's initial world pose from per-frame fits (see the module's rule).

    tip_world: (N, 3) gripper tip per camera frame. None when no frame fits.
    """
    T = T_world_cam @ pose_to_matrix(fits.t, fits.q)
    pw, qw = matrix_to_pose(T)
    reasons = rejection_counts(fits)
    report: dict[str, Any] = {
        "frames_total": len(fits.frames),
        "frames_fitted": int(fits.ok.sum()),
        "rejections": reasons,
        "loo_markers_dropped": int((fits.dropped_marker >= 0).sum()),
    }
    good = np.flatnonzero(fits.ok)
    if len(good) == 0:
        return None
    in_track = fits.frames[good] < len(tip_world)
    dist = np.full(len(good), np.inf)
    dist[in_track] = np.linalg.norm(
        tip_world[fits.frames[good][in_track]] - pw[good][in_track], axis=1
    )
    near = np.flatnonzero(dist < reach_mm)
    reach_frame = int(fits.frames[good][near[0]]) if len(near) else None
    before = good if reach_frame is None else good[fits.frames[good] < reach_frame]
    report["reach_frame"] = reach_frame
    report["reached_before_min_frames"] = len(before) < min_frames
    if len(before) < min_frames:
        before = good[:min_frames]
    keep = robust_keep(pw[before], qw[before], outlier_mad)
    used = before[keep]
    report["rejections"]["pose_outlier"] = int((~keep).sum())
    report.update(
        {
            "frames_used": len(used),
            "first_frame": int(fits.frames[used[0]]),
            "last_frame": int(fits.frames[used[-1]]),
            "rms_mm_median": float(np.median(fits.rms[used])),
            "worst_marker_mm_median": float(np.median(fits.worst[used])),
            "position_spread_mm": float(
                np.median(np.linalg.norm(pw[used] - np.median(pw[used], 0), axis=1))
            ),
        }
    )
    return ObjectPose(np.median(pw[used], axis=0), quat_mean(qw[used]), report)


def observed_markers(
    markers: pd.DataFrame, individual: str, names: list[str], n_frames: int
) -> tuple[FloatArray, np.ndarray]:
    """(n_frames, M, 3) camera-frame marker positions of one instance and the (n_frames, M)
    visibility mask, from a MarkerRow table of one demo. Bodyparts not in `names` raise."""
    sub = markers[markers["individual"] == individual]
    col = pd.Categorical(sub["bodypart"], categories=names).codes.astype(np.int64)
    if (col < 0).any():
        bad = sub["bodypart"].iloc[int(np.flatnonzero(col < 0)[0])]
        raise ValueError(
            f"markers: individual {individual!r}: bodypart {bad!r} is not a "
            f"marker of its template (expected one of {names})"
        )
    frame = sub["frame"].to_numpy(dtype=np.int64)
    obs = np.full((n_frames, len(names), 3), np.nan)
    mask = np.zeros((n_frames, len(names)), bool)
    inside = frame < n_frames
    obs[frame[inside], col[inside]] = sub[["x", "y", "z"]].to_numpy()[inside]
    mask[frame[inside], col[inside]] = True
    return obs, mask
