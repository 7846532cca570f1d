"""Human-like gripper motions: rest-to-rest minimum-jerk segments through via-points, a
per-demo time warp (global speed + per-segment jitter) and a small physiological tremor.

The canonical task phase of every frame (the true time warp) comes out with the motion: at
via-point k the phase is the fraction of the task's *canonical* duration elapsed, and it
runs linearly in time inside each segment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from tptraj.geometry import (
    FloatArray,
    quat_about_axis,
    quat_continuous,
    quat_multiply,
    quat_normalise,
    quat_slerp,
)


def min_jerk(tau: FloatArray) -> FloatArray:
    """Minimum-jerk profile s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ for τ ∈ [0, 1] (any shape)."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau))


def segment_durations(
    canonical: FloatArray, rng: np.random.Generator, speed: float, jitter: float
) -> FloatArray:
    """Per-segment durations (K,) = canonical (K,) warped by lognormal factors (σ = jitter),
    renormalised so the total is exactly `speed` × the canonical total."""
    factors = np.exp(rng.normal(0.0, jitter, len(canonical)))
    warped = canonical * factors
    return warped * (speed * canonical.sum() / warped.sum())


def speed_factors(n: int, ratio: float, rng: np.random.Generator) -> FloatArray:
    """Global duration factors (n,) in [ratio^−½, ratio^½], stratified so that even a small
    set spans most of the range (max/min ≤ ratio, and ≤ √ratio of the median)."""
    u = (rng.permutation(n) + rng.uniform(0.0, 1.0, n)) / n
    return np.exp((u - 0.5) * np.log(ratio))


@dataclass(frozen=True)
class Motion:
    pos: FloatArray  # (T, 3)
    quat: FloatArray  # (T, 4), sign-continuous
    phase: FloatArray  # (T,) canonical task phase in [0, 1]
    segment: np.ndarray  # (T,) int, index of the segment each frame lies in
    via_frames: np.ndarray  # (K + 1,) int, frame index at (or just after) each via-point


def via_point_motion(
    pos: FloatArray, quat: FloatArray, durations: FloatArray, canonical: FloatArray, fps: float
) -> Motion:
    """Sample the via-point motion at `fps`.

    pos (K+1, 3), quat (K+1, 4): via-points; durations (K,) s: this demo's segment times;
    canonical (K,) s: the task's canonical segment times (define the phase).
    """
    if len(pos) != len(durations) + 1 or len(quat) != len(pos) or len(canonical) != len(durations):
        raise ValueError(
            f"via_point_motion: expected K+1 via-points for K segments, got "
            f"{len(pos)} positions, {len(quat)} quaternions, {len(durations)} "
            f"durations, {len(canonical)} canonical durations"
        )
    quat = quat_continuous(quat_normalise(quat))
    bounds = np.concatenate([[0.0], np.cumsum(durations)])
    n_frames = int(np.floor(bounds[-1] * fps + 1e-9)) + 1
    t = np.arange(n_frames) / fps
    seg = np.clip(np.searchsorted(bounds, t, side="right") - 1, 0, len(durations) - 1)
    tau = np.clip((t - bounds[seg]) / durations[seg], 0.0, 1.0)
    s = min_jerk(tau)
    p = pos[seg] + s[:, None] * (pos[seg + 1] - pos[seg])
    q = quat_continuous(quat_slerp(quat[seg], quat[seg + 1], s))
    c_bounds = np.concatenate([[0.0], np.cumsum(canonical)])
    phase = (c_bounds[seg] + tau * canonical[seg]) / c_bounds[-1]
    via_frames = np.minimum(np.ceil(bounds * fps - 1e-9).astype(int), n_frames - 1)
    return Motion(p, q, np.clip(phase, 0.0, 1.0), seg, via_frames)


def smooth_noise(
    n: int, dims: int, sigma: float, rng: np.random.Generator, width_frames: float = 2.0
) -> FloatArray:
    """Band-limited noise (n, dims) with standard deviation ≈ `sigma` (Gaussian-smoothed white
    noise, rescaled so smoothing does not shrink it)."""
    white = rng.normal(0.0, 1.0, (n, dims))
    if width_frames > 0:
        white = gaussian_filter1d(white, width_frames, axis=0, mode="nearest")
        # the stationary gain of a Gaussian kernel of width w is (2√π w)^−½
        white *= np.sqrt(2.0 * np.sqrt(np.pi) * width_frames)
    return sigma * white


def add_tremor(
    motion: Motion, rng: np.random.Generator, tremor_mm: float, tremor_deg: float
) -> Motion:
    """The motion with small smooth position (mm) and orientation (deg) tremor added."""
    n = len(motion.pos)
    dp = smooth_noise(n, 3, tremor_mm, rng)
    rv = np.deg2rad(smooth_noise(n, 3, tremor_deg, rng))
    angle = np.linalg.norm(rv, axis=1)
    axis = rv / np.maximum(angle, 1e-12)[:, None]
    dq = quat_about_axis(axis, angle)
    q = quat_continuous(quat_normalise(quat_multiply(dq, motion.quat)))
    return Motion(motion.pos + dp, q, motion.phase, motion.segment, motion.via_frames)
