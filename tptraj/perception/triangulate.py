"""Stereo triangulation of DLC keypoints (formats.md §3, method A).

Pixels are undistorted to normalised coordinates with the calibration's distortion and
triangulated with P1 = [I|0], P2 = [R|T], so points come out in the *physical* left-camera
frame (mm). Among the candidates of a keypoint above the likelihood cut-off (the reader has
already made the others missing), the left/right pair with the smallest epipolar distance is
taken. Each point is then checked: epipolar distance, cheirality (Z > 0 in both cameras),
depth range, reprojection error in both views and temporal continuity; a failed point is
counted by reason and never written. Everything but the continuity check, which walks each
keypoint's track, is vectorised over frames × keypoints × candidate pairs.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import pandas as pd

from tptraj.geometry import FloatArray
from tptraj.perception.calibration import StereoCalibration
from tptraj.perception.dlc import DlcTable

# status codes per (frame, keypoint); index into REASONS
OK, MISSING_LEFT, MISSING_RIGHT, MISSING_BOTH, EPIPOLAR, CHEIRALITY, DEPTH, REPROJ, JUMP = range(9)
REASONS = (
    "ok",
    "missing_left",
    "missing_right",
    "missing_both",
    "epipolar",
    "cheirality",
    "depth_range",
    "reprojection",
    "continuity",
)


@dataclass(frozen=True)
class TriangulationChecks:
    """Per-point limits (TriangulateParams). max_jump_mm None: no continuity check."""

    max_epipolar_px: float
    max_reproj_px: float
    min_depth_mm: float
    max_depth_mm: float
    max_jump_mm: float | None = None
    continuity_frames: int = 3


@dataclass(frozen=True)
class Triangulated:
    """points: (F, K, 3) left-camera mm (NaN unless status OK); reproj_px: (F, K) worst of the
    two views; epipolar_px: (F, K); likelihood: (F, K) the smaller of the pair's; status: (F, K)
    codes into REASONS."""

    points: FloatArray
    reproj_px: FloatArray
    epipolar_px: FloatArray
    likelihood: FloatArray
    status: np.ndarray

    def counts(self, columns: np.ndarray | None = None) -> dict[str, int]:
        """Keypoint entries per outcome, over all keypoints or the given keypoint columns."""
        status = self.status if columns is None else self.status[:, columns]
        codes = np.bincount(status.ravel(), minlength=len(REASONS))
        return {name: int(c) for name, c in zip(REASONS, codes, strict=True)}


def _undistort(xy: FloatArray, K: FloatArray, D: FloatArray) -> FloatArray:
    """Normalised image coordinates (..., 2) of raw pixels (..., 2); NaN stays NaN."""
    flat = xy.reshape(-1, 2)
    finite = np.isfinite(flat).all(axis=1)
    out = np.full_like(flat, np.nan)
    if finite.any():
        pts = np.ascontiguousarray(flat[finite], dtype=np.float64).reshape(-1, 1, 2)
        out[finite] = cv2.undistortPoints(pts, K, D).reshape(-1, 2)
    return out.reshape(xy.shape)


def _skew(v: FloatArray) -> FloatArray:
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def _project(
    points: FloatArray, rvec: FloatArray, tvec: FloatArray, K: FloatArray, D: FloatArray
) -> FloatArray:
    """Pixels (N, 2) of points (N, 3) through a distorted pinhole camera."""
    if len(points) == 0:
        return np.zeros((0, 2))
    px, _ = cv2.projectPoints(np.ascontiguousarray(points).reshape(-1, 1, 3), rvec, tvec, K, D)
    return np.asarray(px, dtype=np.float64).reshape(-1, 2)


def triangulate_views(
    calib: StereoCalibration, left: DlcTable, right: DlcTable, checks: TriangulationChecks
) -> Triangulated:
    """Triangulate two tables already aligned by `check_stereo_pair` (same frames and keys)."""
    xl, xr = left.xy, right.xy  # (F, K, C, 2)
    n_f, n_k = xl.shape[:2]
    nl = _undistort(xl, calib.K1, calib.D1)
    nr = _undistort(xr, calib.K2, calib.D2)
    hl = np.concatenate([nl, np.ones((*nl.shape[:-1], 1))], axis=-1)  # (F, K, C, 3)
    hr = np.concatenate([nr, np.ones((*nr.shape[:-1], 1))], axis=-1)
    E = _skew(calib.T) @ calib.R
    # epipolar lines in the right image of every left candidate, and vice versa, for all pairs
    lines_r = np.einsum("ij,fkcj->fkci", E, hl)  # (F, K, Cl, 3)
    lines_l = np.einsum("ji,fkcj->fkci", E, hr)  # (F, K, Cr, 3) = Eᵀ x_r
    alg = np.einsum("fkdi,fkci->fkcd", hr, lines_r)  # x_rᵀ E x_l, (F, K, Cl, Cr)
    d_r = np.abs(alg) / np.linalg.norm(lines_r[..., :2], axis=-1)[..., :, None] * calib.K2[0, 0]
    d_l = np.abs(alg) / np.linalg.norm(lines_l[..., :2], axis=-1)[..., None, :] * calib.K1[0, 0]
    epi = 0.5 * (d_l + d_r)  # symmetric epipolar distance (px)
    epi = np.where(np.isfinite(epi), epi, np.inf)
    n_cr = epi.shape[-1]
    best = epi.reshape(n_f, n_k, -1).argmin(axis=-1)
    cl, cr = np.divmod(best, n_cr)
    fi, ki = np.meshgrid(np.arange(n_f), np.arange(n_k), indexing="ij")
    epi_best = epi[fi, ki, cl, cr]
    has_l = np.isfinite(nl[..., 0]).any(axis=-1)
    has_r = np.isfinite(nr[..., 0]).any(axis=-1)
    status = np.full((n_f, n_k), OK, np.int64)
    status[~has_l & has_r] = MISSING_LEFT
    status[has_l & ~has_r] = MISSING_RIGHT
    status[~has_l & ~has_r] = MISSING_BOTH
    status[(status == OK) & (epi_best > checks.max_epipolar_px)] = EPIPOLAR

    pl, pr = nl[fi, ki, cl], nr[fi, ki, cr]  # (F, K, 2)
    lik = np.minimum(left.likelihood[fi, ki, cl], right.likelihood[fi, ki, cr])
    raw_l, raw_r = xl[fi, ki, cl], xr[fi, ki, cr]
    todo = status == OK
    pts = np.full((n_f, n_k, 3), np.nan)
    reproj = np.full((n_f, n_k), np.nan)
    if todo.any():
        P1 = np.hstack([np.eye(3), np.zeros((3, 1))])
        P2 = np.hstack([calib.R, calib.T[:, None]])
        hom = cv2.triangulatePoints(
            P1, P2, np.ascontiguousarray(pl[todo].T), np.ascontiguousarray(pr[todo].T)
        )
        X = (hom[:3] / hom[3]).T  # (N, 3) left camera frame
        z_l = X[:, 2]
        z_r = (X @ calib.R.T + calib.T)[:, 2]
        code = np.full(len(X), OK)
        code[(z_l <= 0) | (z_r <= 0)] = CHEIRALITY
        code[(code == OK) & ((z_l < checks.min_depth_mm) | (z_l > checks.max_depth_mm))] = DEPTH
        front = code == OK
        rvec_r = np.asarray(cv2.Rodrigues(calib.R)[0], dtype=np.float64)
        err = np.full(len(X), np.nan)
        e_l = np.linalg.norm(
            _project(X[front], np.zeros(3), np.zeros(3), calib.K1, calib.D1) - raw_l[todo][front],
            axis=1,
        )
        e_r = np.linalg.norm(
            _project(X[front], rvec_r.ravel(), calib.T, calib.K2, calib.D2) - raw_r[todo][front],
            axis=1,
        )
        err[front] = np.maximum(e_l, e_r)
        code[front & (err > checks.max_reproj_px)] = REPROJ
        status[todo] = code
        good = code == OK
        idx = np.argwhere(todo)[good]
        pts[idx[:, 0], idx[:, 1]] = X[good]
        reproj[idx[:, 0], idx[:, 1]] = err[good]
    if checks.max_jump_mm is not None:
        jump = continuity_outliers(
            left.frames, pts, status == OK, checks.max_jump_mm, checks.continuity_frames
        )
        status[jump] = JUMP
        pts[jump], reproj[jump] = np.nan, np.nan
    return Triangulated(pts, reproj, np.where(np.isfinite(epi_best), epi_best, np.nan), lik, status)


def continuity_outliers(
    frames: np.ndarray, points: FloatArray, ok: np.ndarray, max_jump_mm: float, window: int
) -> np.ndarray:
    """(F, K) bool: accepted points that leave their keypoint's track (formats.md §3: a wrong
    match along the epipolar line reprojects perfectly but ruins depth).

    frames: (F,) frame numbers; points: (F, K, 3) mm; ok: (F, K) the points to check. A point is
    compared with the straight line between the keypoint's previous and next accepted points,
    each at most `window` frames away, so steady motion of any speed passes; it is rejected when
    it lies more than `max_jump_mm` from that line. The worst point of a neighbourhood goes
    first and the rest are judged again without it, so one spike does not condemn the good
    neighbours whose lines it bends. A point without an accepted neighbour on both sides (a
    track's ends, beside gaps) is not judged: nothing says which side is wrong (judging them by
    extrapolation, tried on the synthetic lab, lost ~100 more clean points and caught no more
    wrong ones: motion starts and stops where tracks break); a wrong point there can still
    bend its neighbour's line.
    """
    out = np.zeros(ok.shape, dtype=bool)
    for k in range(ok.shape[1]):
        rows = np.flatnonzero(ok[:, k])
        while len(rows) >= 3:
            f, p = frames[rows].astype(np.float64), points[rows, k]
            step = np.diff(f)
            inner = (step[:-1] <= window) & (step[1:] <= window)
            w = (f[1:-1] - f[:-2]) / (f[2:] - f[:-2])
            line = p[:-2] + w[:, None] * (p[2:] - p[:-2])
            dev = np.where(inner, np.linalg.norm(p[1:-1] - line, axis=1), 0.0)
            dev = np.concatenate([[0.0], dev, [0.0]])  # (n,) one per accepted point
            worst = (dev > max_jump_mm) & (dev >= np.roll(dev, 1)) & (dev >= np.roll(dev, -1))
            if not worst.any():
                break
            out[rows[worst], k] = True
            rows = rows[~worst]
    return out


def markers_frame(
    demo_id: str, frames: np.ndarray, keys: list[tuple[str, str]], tri: Triangulated
) -> pd.DataFrame:
    """MarkerRow table of the accepted points, ordered by frame then file key order."""
    f_idx, k_idx = np.nonzero(tri.status == OK)
    inds = np.array([k[0] for k in keys], dtype=object)
    parts = np.array([k[1] for k in keys], dtype=object)
    return pd.DataFrame(
        {
            "demo_id": np.full(len(f_idx), demo_id, dtype=object),
            "frame": frames[f_idx].astype(np.int64),
            "individual": inds[k_idx],
            "bodypart": parts[k_idx],
            "x": tri.points[f_idx, k_idx, 0],
            "y": tri.points[f_idx, k_idx, 1],
            "z": tri.points[f_idx, k_idx, 2],
            "reproj_px": tri.reproj_px[f_idx, k_idx],
            "epipolar_px": tri.epipolar_px[f_idx, k_idx],
            "likelihood": tri.likelihood[f_idx, k_idx],
        }
    )
