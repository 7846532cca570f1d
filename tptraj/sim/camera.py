"""The stereo rig (ZED-like, overhead) and the DeepLabCut detector's error model.

Conventions (formats.md §3): OpenCV camera frames (x right, y down, z forward), origin at the
left optical centre; X_right = R · X_left + T with T ≈ (−B, 0, 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.signal import lfilter

from schemas.params.simulate import CameraParams, DlcParams
from schemas.truth import MarkerState
from tptraj.geometry import FloatArray

# codes of the marker states (schemas.truth.MarkerState), in that order
STATES: tuple[MarkerState, ...] = (
    "visible",
    "outlier",
    "swap",
    "lowconf",
    "missing",
    "nan_l1",
    "placeholder",
    "outside",
)
CODE = {name: i for i, name in enumerate(STATES)}


@dataclass(frozen=True)
class StereoRig:
    K1: FloatArray  # (3, 3)
    D1: FloatArray  # (5,)
    K2: FloatArray
    D2: FloatArray
    R: FloatArray  # (3, 3) left -> right
    T: FloatArray  # (3,)
    width: int
    height: int
    T_world_cam: FloatArray  # (4, 4) left camera -> world


def make_rig(
    params: CameraParams,
    R_world_table: FloatArray,
    table_centre: FloatArray,
    rng: np.random.Generator,
) -> StereoRig:
    """An overhead rig `height_mm` above the table, its optical axis tilted by `tilt_deg`
    about the table's long (x) axis so that it passes through the table centre; image x runs
    along the long side. The two eyes get slightly different intrinsics and distortion."""
    f = params.focal_px
    w, h = params.image_width, params.image_height

    def intrinsics() -> tuple[FloatArray, FloatArray]:
        k = np.array(
            [
                [f * rng.uniform(0.998, 1.002), 0.0, w / 2 + rng.uniform(-12, 12)],
                [0.0, f * rng.uniform(0.998, 1.002), h / 2 + rng.uniform(-8, 8)],
                [0.0, 0.0, 1.0],
            ]
        )
        d = np.array(
            [
                params.k1 * rng.uniform(0.9, 1.1),
                params.k2 * rng.uniform(0.9, 1.1),
                rng.uniform(-3e-4, 3e-4),
                rng.uniform(-3e-4, 3e-4),
                0.0,
            ]
        )
        return k, d

    k1, d1 = intrinsics()
    k2, d2 = intrinsics()
    # the factory extrinsics the lab observed (formats.md §3), a rotation of ~0.9°
    rot, _ = cv2.Rodrigues(np.array([0.0122, -0.0086, -0.0022]))
    t = np.array([-params.baseline_mm, rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)])
    # optical axis: down, tilted about the table's x axis so it passes the table centre
    tilt = np.deg2rad(params.tilt_deg)
    z_t = np.array([0.0, np.sin(tilt), -np.cos(tilt)])
    x_t = np.array([1.0, 0.0, 0.0])
    y_t = np.cross(z_t, x_t)
    origin_t = -params.height_mm / np.cos(tilt) * z_t
    T = np.eye(4)
    T[:3, :3] = R_world_table @ np.stack([x_t, y_t, z_t], axis=1)
    T[:3, 3] = table_centre + R_world_table @ origin_t
    return StereoRig(k1, d1, k2, d2, np.asarray(rot, dtype=np.float64), t, w, h, T)


def project(rig: StereoRig, points_cam: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Pixel coordinates (N, 2) in the left and right images of points (N, 3) in the left
    camera frame, with lens distortion (cv2.projectPoints)."""
    pts = np.ascontiguousarray(points_cam, dtype=np.float64).reshape(-1, 1, 3)
    left, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), rig.K1, rig.D1)
    rvec, _ = cv2.Rodrigues(rig.R)
    right, _ = cv2.projectPoints(pts, rvec, rig.T, rig.K2, rig.D2)
    return (
        np.asarray(left, dtype=np.float64).reshape(-1, 2),
        np.asarray(right, dtype=np.float64).reshape(-1, 2),
    )


def markov_runs(enter: FloatArray, mean_run: float, rng: np.random.Generator) -> np.ndarray:
    """A 2-state Markov chain per column: enter (T, M) per-frame entry probabilities, runs
    leave with probability 1/mean_run. Returns the (T, M) boolean 'in a run' mask."""
    n, m = enter.shape
    u = rng.uniform(0.0, 1.0, (n, m))
    out = np.zeros((n, m), dtype=bool)
    leave = 1.0 / mean_run
    state = u[0] < enter[0] / (enter[0] + leave)
    out[0] = state
    for i in range(1, n):
        state = np.where(state, u[i] >= leave, u[i] < enter[i])
        out[i] = state
    return out


def ar1_noise(
    shape: tuple[int, ...], sigma: float, rho: float, rng: np.random.Generator
) -> FloatArray:
    """Stationary AR(1) noise along axis 0 with standard deviation sigma and lag-1 rho."""
    white = rng.normal(0.0, sigma * np.sqrt(1.0 - rho**2), shape)
    zi = rho * rng.normal(0.0, sigma, (1, *shape[1:]))
    out, _ = lfilter([1.0], [1.0, -rho], white, axis=0, zi=zi)
    return np.asarray(out)


def detect(
    uv: FloatArray,
    occluded: np.ndarray,
    neighbour: np.ndarray,
    width: int,
    height: int,
    params: DlcParams,
    rng: np.random.Generator,
) -> tuple[FloatArray, np.ndarray]:
    """DLC's output for one camera.

    uv: (T, M, 2) true pixel positions of the M markers; occluded: (T, M) bool; neighbour:
    (M,) index of the nearest other marker of the same individual (for swaps).
    Returns values (T, M, 3) = x, y, likelihood (NaN x, y where missing) and state codes (T, M).
    """
    n, m = occluded.shape
    inside = (
        (uv[..., 0] >= 0)
        & (uv[..., 0] <= width - 1)
        & (uv[..., 1] >= 0)
        & (uv[..., 1] <= height - 1)
    )
    noisy = uv + ar1_noise((n, m, 2), params.pixel_noise_px, params.noise_rho, rng)
    state = np.full((n, m), CODE["visible"], dtype=np.int64)
    lik = 1.0 - rng.beta(1.0, 30.0, (n, m))
    low = rng.uniform(0.0, 1.0, (n, m)) < 0.03
    lik = np.where(low, rng.uniform(0.1, 0.6, (n, m)), lik)
    xy = noisy.copy()

    visible = inside & ~occluded
    u = rng.uniform(0.0, 1.0, (n, m))
    is_out = visible & (u < params.outlier_fraction)
    swap = is_out & (u < 0.5 * params.outlier_fraction)
    offset = rng.uniform(10.0, 50.0, (n, m))
    angle = rng.uniform(-np.pi, np.pi, (n, m))
    shifted = uv + np.stack([offset * np.cos(angle), offset * np.sin(angle)], axis=-1)
    xy = np.where((is_out & ~swap)[..., None], shifted, xy)
    xy = np.where(swap[..., None], noisy[:, neighbour], xy)
    state[is_out & ~swap] = CODE["outlier"]
    state[swap] = CODE["swap"]
    lik = np.where(is_out, rng.uniform(0.6, 0.95, (n, m)), lik)

    hidden = ~visible
    v = rng.uniform(0.0, 1.0, (n, m))
    p1 = params.placeholder_fraction
    p2 = p1 + params.nan_likelihood_one_fraction
    p3 = p2 + params.lowconf_fraction
    kind = np.where(
        v < p1,
        CODE["placeholder"],
        np.where(v < p2, CODE["nan_l1"], np.where(v < p3, CODE["lowconf"], CODE["missing"])),
    )
    kind = np.where(inside | (kind == CODE["placeholder"]), kind, CODE["outside"])
    state = np.where(hidden, kind, state)
    lowconf_xy = uv + rng.normal(0.0, 25.0, (n, m, 2))
    xy = np.where((state == CODE["lowconf"])[..., None], lowconf_xy, xy)
    lik = np.where(state == CODE["lowconf"], rng.uniform(0.1, 0.6, (n, m)), lik)
    lik = np.where(
        (state == CODE["missing"]) | (state == CODE["outside"]), rng.beta(1.0, 40.0, (n, m)), lik
    )
    lik = np.where(state == CODE["nan_l1"], 1.0, lik)
    lik = np.where(state == CODE["placeholder"], 0.0, lik)

    # a detection cannot lie outside the image: such off detections become missing
    off = (xy[..., 0] < 0) | (xy[..., 0] > width - 1) | (xy[..., 1] < 0) | (xy[..., 1] > height - 1)
    demote = off & np.isin(state, [CODE["visible"], CODE["outlier"], CODE["swap"], CODE["lowconf"]])
    state[demote] = CODE["missing"]
    lik = np.where(demote, rng.beta(1.0, 40.0, (n, m)), lik)
    empty = np.isin(state, [CODE["missing"], CODE["nan_l1"], CODE["outside"]])
    xy = np.where(empty[..., None], np.nan, xy)
    xy = np.where((state == CODE["placeholder"])[..., None], 0.0, xy)
    return np.concatenate([xy, lik[..., None]], axis=-1), state
