"""Quaternions (scalar-last: x, y, z, w), rigid transforms, frames and rigid fitting.

The one geometry module of the project: every stage and model uses these functions rather than
its own. Arrays broadcast over leading dimensions; shapes are documented as (..., 4) etc.
"""

from __future__ import annotations

import warnings

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

FloatArray = NDArray[np.float64]

AXES = {"x": 0, "y": 1, "z": 2}


def axis_vector(axis: str) -> FloatArray:
    """Unit vector of a signed axis name ('x', '-z', ...). Shape (3,)."""
    sign = -1.0 if axis.startswith("-") else 1.0
    name = axis.lstrip("+-")
    if name not in AXES:
        raise ValueError(f"axis: expected one of x, y, z (optionally signed), got {axis!r}")
    vec = np.zeros(3)
    vec[AXES[name]] = sign
    return vec


# --- quaternions ------------------------------------------------------------------------


def quat_normalise(q: ArrayLike) -> FloatArray:
    """Unit quaternions. q: (..., 4)."""
    q = np.asarray(q, dtype=np.float64)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(norm == 0):
        raise ValueError("quat_normalise: a zero quaternion has no rotation")
    return q / norm


def quat_multiply(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Hamilton product a ⊗ b (apply b first, then a). a, b: (..., 4) -> (..., 4)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def quat_conjugate(q: ArrayLike) -> FloatArray:
    """Inverse of a unit quaternion. q: (..., 4)."""
    q = np.asarray(q, dtype=np.float64).copy()
    q[..., :3] *= -1
    return q


def quat_rotate(q: ArrayLike, v: ArrayLike) -> FloatArray:
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4)."""
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    u = q[..., :3]
    w = q[..., 3:4]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_to_matrix(q: ArrayLike) -> FloatArray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4)."""
    q = np.asarray(q, dtype=np.float64)
    flat = q.reshape(-1, 4)
    return Rotation.from_quat(flat).as_matrix().reshape(*q.shape[:-1], 3, 3)


def matrix_to_quat(matrix: ArrayLike) -> FloatArray:
    """Unit quaternions (..., 4), w ≥ 0, of rotation matrices (..., 3, 3)."""
    m = np.asarray(matrix, dtype=np.float64)
    flat = Rotation.from_matrix(m.reshape(-1, 3, 3)).as_quat(canonical=True)
    return flat.reshape(*m.shape[:-2], 4)


def quat_from_scalar_first(q_wxyz: ArrayLike) -> FloatArray:
    """(q0, qx, qy, qz) as NDI writes them -> (qx, qy, qz, qw). Shape (..., 4)."""
    q = np.asarray(q_wxyz, dtype=np.float64)
    return np.concatenate([q[..., 1:4], q[..., 0:1]], axis=-1)


def quat_about_axis(axis: ArrayLike, angle: ArrayLike) -> FloatArray:
    """Quaternions rotating by `angle` (rad, shape (...)) about the unit `axis` (3,)."""
    axis = np.asarray(axis, dtype=np.float64)
    half = 0.5 * np.asarray(angle, dtype=np.float64)[..., None]
    return np.concatenate([np.sin(half) * axis, np.cos(half)], axis=-1)


def quat_positive_w(q: ArrayLike) -> FloatArray:
    """Quaternions (..., 4) with qw ≥ 0: q and −q are one rotation, so one representative of
    each (a feature that does not jump between them; it still jumps across qw = 0, 180°)."""
    q = np.asarray(q, dtype=np.float64)
    return np.where(q[..., 3:] < 0, -q, q)


def quat_hemisphere_of(q: ArrayLike, reference: ArrayLike) -> FloatArray:
    """Quaternions q (..., 4) flipped where q · reference < 0 (reference broadcasts against
    q): per element, for sets that are close to the reference (demos at one phase, their
    mean), so that averaging or differencing them does not mix q with −q."""
    q = np.asarray(q, dtype=np.float64)
    dots = np.sum(q * np.asarray(reference, dtype=np.float64), axis=-1, keepdims=True)
    return np.where(dots < 0, -q, q)


def quat_continuous(q: ArrayLike) -> FloatArray:
    """Flip signs along a sequence so consecutive quaternions have q_t · q_{t-1} ≥ 0.

    q: (T, 4). Never forces a hemisphere per step: a trajectory that winds through 360°
    legitimately ends at −q_0.
    """
    q = np.asarray(q, dtype=np.float64).copy()
    if len(q) < 2:
        return q
    dots = np.einsum("ij,ij->i", q[1:], q[:-1])
    flips = np.concatenate([[1.0], np.cumprod(np.where(dots < 0, -1.0, 1.0))])
    return q * flips[:, None]


def quat_slerp(q0: ArrayLike, q1: ArrayLike, t: ArrayLike) -> FloatArray:
    """Spherical interpolation between unit quaternions q0, q1 (..., 4) at fractions t (...)."""
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.sin(theta)
    small = sin_theta < 1e-9
    safe = np.where(small, 1.0, sin_theta)
    w0 = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    w1 = np.where(small, t, np.sin(t * theta) / safe)
    return quat_normalise(w0 * q0 + w1 * q1)


def quat_mean(q: ArrayLike, weights: ArrayLike | None = None) -> FloatArray:
    """Normalised weighted average of quaternions (N, 4) after aligning them to the first's
    hemisphere. Accurate for the tightly clustered sets it is used on (noisy per-frame fits,
    samples mapped onto one DTW step)."""
    q = np.asarray(q, dtype=np.float64)
    w = np.ones(len(q)) if weights is None else np.asarray(weights, dtype=np.float64)
    signs = np.where(q @ q[0] < 0, -1.0, 1.0)
    return quat_normalise(np.sum(w[:, None] * signs[:, None] * q, axis=0))


def quat_sign_free_mean(q: ArrayLike) -> FloatArray:
    """The mean rotation of quaternions q (K, 4) whatever their signs: the principal
    eigenvector of Σ q qᵀ (Markley's average; q and −q contribute alike, so it suits widely
    spread sets, unlike `quat_mean`), signed as most of q already are (ties: the first's)."""
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 4 or len(q) == 0:
        raise ValueError(f"quat_sign_free_mean: expected q of shape (K ≥ 1, 4), got {q.shape}")
    _, vectors = np.linalg.eigh(q.T @ q)
    mean = vectors[:, -1]
    dots = q @ mean
    agree, disagree = int(np.sum(dots > 0)), int(np.sum(dots < 0))
    if disagree > agree or (disagree == agree and dots[0] < 0):
        mean = -mean
    return quat_normalise(mean)


def quat_mean_grouped(q: ArrayLike, groups: ArrayLike, n_groups: int) -> FloatArray:
    """`quat_mean` of each group at once: q (K, 4), groups (K,) integer labels in
    [0, n_groups), every label present. Each member is sign-aligned to its group's first
    member (in order of appearance) before the normalised sum. Returns (n_groups, 4)."""
    q = np.asarray(q, dtype=np.float64)
    g = np.asarray(groups, dtype=np.int64)
    if q.shape != (len(g), 4):
        raise ValueError(f"quat_mean_grouped: expected q (K, 4) with K = {len(g)}, got {q.shape}")
    counts = np.bincount(g, minlength=n_groups)
    if len(counts) != n_groups or np.any(counts == 0):
        raise ValueError(f"quat_mean_grouped: expected every label in [0, {n_groups}) present")
    order = np.argsort(g, kind="stable")
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    first = q[order[starts]]
    signs = np.where(np.einsum("ij,ij->i", q, first[g]) < 0, -1.0, 1.0)
    total = np.zeros((n_groups, 4))
    np.add.at(total, g, signs[:, None] * q)
    return quat_normalise(total)


def ndq(q_pred: ArrayLike, q_true: ArrayLike) -> FloatArray:
    """Norm of the difference of quaternions, min(‖q̂ − q‖, ‖q̂ + q‖) ∈ [0, √2]. (..., 4) -> (...)."""
    a = np.asarray(q_pred, dtype=np.float64)
    b = np.asarray(q_true, dtype=np.float64)
    return np.minimum(np.linalg.norm(a - b, axis=-1), np.linalg.norm(a + b, axis=-1))


def quat_angle(q_a: ArrayLike, q_b: ArrayLike) -> FloatArray:
    """Rotation angle (rad) between unit quaternions. (..., 4) -> (...)."""
    dot = np.abs(np.sum(np.asarray(q_a) * np.asarray(q_b), axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def wrap_angle(angle: ArrayLike) -> FloatArray:
    """Angles (rad) wrapped into [−π, π]: one beyond ±π comes back as the same turn the short
    way round (350° as −10°); one within ±π comes back as it was, bit for bit, so a caller's
    in-range values are not rounded. (...) -> (...)."""
    a = np.asarray(angle, dtype=np.float64)
    return np.where(np.abs(a) > np.pi, np.mod(a + np.pi, 2 * np.pi) - np.pi, a)


def yaw_about(q: ArrayLike, up: ArrayLike) -> FloatArray:
    """Heading angle (rad) about `up` (3,) of rotations q (..., 4): the angle of the rotated
    reference horizontal axis projected onto the plane normal to `up`."""
    up = np.asarray(up, dtype=np.float64)
    ref = np.eye(3)[int(np.argmin(np.abs(up)))]
    ref = ref - up * (ref @ up)
    ref /= np.linalg.norm(ref)
    other = np.cross(up, ref)
    v = quat_rotate(q, np.broadcast_to(ref, (*np.shape(q)[:-1], 3)))
    return np.arctan2(v @ other, v @ ref)


# --- rigid transforms -------------------------------------------------------------------


def pose_to_matrix(p: ArrayLike, q: ArrayLike) -> FloatArray:
    """4x4 transforms (..., 4, 4) from positions (..., 3) and unit quaternions (..., 4)."""
    p = np.asarray(p, dtype=np.float64)
    rot = quat_to_matrix(q)
    out = np.zeros((*p.shape[:-1], 4, 4))
    out[..., :3, :3] = rot
    out[..., :3, 3] = p
    out[..., 3, 3] = 1.0
    return out


def matrix_to_pose(matrix: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(positions (..., 3), quaternions (..., 4)) of 4x4 transforms (..., 4, 4)."""
    m = np.asarray(matrix, dtype=np.float64)
    return m[..., :3, 3].copy(), matrix_to_quat(m[..., :3, :3])


def invert_transform(matrix: ArrayLike) -> FloatArray:
    """Inverse of rigid 4x4 transforms (..., 4, 4)."""
    m = np.asarray(matrix, dtype=np.float64)
    rot_t = np.swapaxes(m[..., :3, :3], -1, -2)
    out = np.zeros_like(m)
    out[..., :3, :3] = rot_t
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rot_t, m[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def apply_transform(matrix: ArrayLike, points: ArrayLike) -> FloatArray:
    """Map points (..., 3) through 4x4 transforms (..., 4, 4) (broadcasting)."""
    m = np.asarray(matrix, dtype=np.float64)
    pts = np.asarray(points, dtype=np.float64)
    return np.einsum("...ij,...j->...i", m[..., :3, :3], pts) + m[..., :3, 3]


def check_rotation_matrix(rot: ArrayLike, name: str, tol: float = 1e-6) -> None:
    """Raise unless `rot` (3, 3) is orthonormal with det +1."""
    rot = np.asarray(rot, dtype=np.float64)
    if rot.shape != (3, 3) or not np.all(np.isfinite(rot)):
        raise ValueError(f"{name}: expected a finite 3x3 rotation, got shape {rot.shape}")
    err = np.max(np.abs(rot.T @ rot - np.eye(3)))
    if err > tol:
        raise ValueError(f"{name}: expected orthonormal (|RᵀR−I|∞ ≤ {tol:g}), got {err:.3g}")
    det = np.linalg.det(rot)
    if abs(det - 1.0) > 1e-3:
        raise ValueError(f"{name}: expected det +1 (a rotation), got {det:.6f}")


def paired_frame(origin: ArrayLike, toward: ArrayLike, up: ArrayLike) -> FloatArray:
    """Rotation matrices (..., 3, 3) of frames at `origin` whose x axis points horizontally
    toward `toward` and whose z axis is `up` (3,). origin, toward: (..., 3)."""
    up = np.asarray(up, dtype=np.float64)
    d = np.asarray(toward, dtype=np.float64) - np.asarray(origin, dtype=np.float64)
    d = d - (d @ up)[..., None] * up
    norm = np.linalg.norm(d, axis=-1, keepdims=True)
    if np.any(norm < 1e-9):
        raise ValueError("paired_frame: the two objects are vertically aligned; no heading")
    x = d / norm
    y = np.cross(up, x)
    z = np.broadcast_to(up, x.shape)
    return np.stack([x, y, z], axis=-1)


# --- rigid fitting ----------------------------------------------------------------------


class DegenerateMarkerSet(ValueError):
    """Too few or (nearly) collinear markers: the rotation is not determined."""

    def __init__(self, n: int, ratio: float, what: str = "visible markers") -> None:
        self.n = n
        self.ratio = ratio
        super().__init__(
            f"DegenerateMarkerSet: {n} {what}, singular-value ratio σ2/σ1 = {ratio:.3g}; "
            "expected ≥ 3 non-collinear markers (σ2/σ1 > 0.05)"
        )


def collinearity_ratio(points: ArrayLike) -> float:
    """σ2/σ1 of the centred points (N, 3); 0 for collinear sets."""
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) < 2:
        return 0.0
    sv = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)
    return float(sv[1] / sv[0]) if sv[0] > 0 else 0.0


def rigid_fit(
    template: ArrayLike,
    observed: ArrayLike,
    weights: ArrayLike | None = None,
    min_ratio: float = 0.05,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Rigid transform with observed ≈ R·template + t, fitted over corresponding markers.

    template, observed: (N, 3), N ≥ 3, non-collinear. Returns (q (4,), t (3,), residuals (N,)),
    residuals being the per-marker distances after the fit. Raises DegenerateMarkerSet.
    """
    m = np.asarray(template, dtype=np.float64)
    p = np.asarray(observed, dtype=np.float64)
    if m.shape != p.shape or m.ndim != 2 or m.shape[1] != 3:
        raise ValueError(
            f"rigid_fit: expected template and observed of one shape (N, 3), got {m.shape} "
            f"and {p.shape}"
        )
    n = len(m)
    ratio = collinearity_ratio(m)
    if n < 3 or ratio <= min_ratio:
        raise DegenerateMarkerSet(n, ratio)
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=np.float64)
    m_bar = (w[:, None] * m).sum(0) / w.sum()
    p_bar = (w[:, None] * p).sum(0) / w.sum()
    with warnings.catch_warnings():
        # scipy only warns on ill-defined rotations; a fit we cannot trust is an error here
        warnings.simplefilter("error", UserWarning)
        try:
            rot, _ = Rotation.align_vectors(p - p_bar, m - m_bar, weights=w)
        except UserWarning as err:
            raise DegenerateMarkerSet(n, ratio) from err
    t = p_bar - rot.apply(m_bar)
    residuals = np.linalg.norm(rot.apply(m) + t - p, axis=1)
    return rot.as_quat(canonical=True), t, residuals


# --- quaternion helpers for linear-Gaussian models (tptraj.models) --------------------------


def quat_left_matrix(q: ArrayLike) -> FloatArray:
    """Matrices L (..., 4, 4) with L(a) @ b == quat_multiply(a, b) for b (4,): the product
    with a fixed left factor is linear (and orthogonal for unit a), so Gaussians over
    quaternion components map through it exactly."""
    q = np.asarray(q, dtype=np.float64)
    x, y, z, w = np.moveaxis(q, -1, 0)
    rows = [
        [w, -z, y, x],
        [z, w, -x, y],
        [-y, x, w, z],
        [-x, -y, -z, w],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def quat_align_sequences(q: ArrayLike, reference: ArrayLike) -> FloatArray:
    """Flip whole sequences q (..., T, 4) so each agrees with `reference` (T, 4) on average
    (Σ_t q_t·ref_t ≥ 0). Per-sequence, never per-step: sign continuity along each sequence is
    kept (a trajectory that winds through 360° stays continuous)."""
    q = np.asarray(q, dtype=np.float64)
    dots = np.einsum("...ti,ti->...", q, np.asarray(reference, dtype=np.float64))
    return q * np.where(dots < 0, -1.0, 1.0)[..., None, None]


def rigid_fit_batch(
    template: ArrayLike, observed: ArrayLike, mask: ArrayLike, min_ratio: float = 0.05
) -> tuple[FloatArray, FloatArray, FloatArray, np.ndarray]:
    """`rigid_fit` over many marker sets at once (weighted Kabsch by batched SVD).

    template: (M, 3) object-frame markers; observed: (N, M, 3); mask: (N, M) bool, the markers
    visible in each set (masked entries of `observed` are ignored, NaN allowed).
    Returns q (N, 4), t (N, 3), residuals (N, M) (NaN where masked) and ok (N,): False where
    the visible template subset has < 3 markers or σ2/σ1 ≤ min_ratio (DegenerateMarkerSet);
    q, t of such sets are the identity and zeros.
    """
    m = np.asarray(template, dtype=np.float64)
    p = np.asarray(observed, dtype=np.float64)
    w = np.asarray(mask, dtype=bool)
    wf = w.astype(np.float64)
    n_vis = wf.sum(axis=1)
    safe_n = np.maximum(n_vis, 1.0)[:, None]
    p0 = np.where(w[..., None], p, 0.0)
    m_bar = wf @ m / safe_n  # (N, 3)
    p_bar = np.einsum("nm,nmi->ni", wf, p0) / safe_n
    mc = (m[None] - m_bar[:, None]) * wf[..., None]  # (N, M, 3), zero where masked
    pc = (p0 - p_bar[:, None]) * wf[..., None]
    # singular values of the centred visible subset = √ eigenvalues of its 3x3 scatter matrix
    # (a batched symmetric eigensolve is several times cheaper than an (N, M, 3) SVD)
    ev = np.clip(np.linalg.eigvalsh(np.einsum("nmi,nmj->nij", mc, mc)), 0.0, None)
    sv = np.sqrt(ev[:, ::-1])  # (N, 3), descending
    ratio = np.where(sv[:, 0] > 0, sv[:, 1] / np.where(sv[:, 0] > 0, sv[:, 0], 1.0), 0.0)
    ok = (n_vis >= 3) & (ratio > min_ratio)
    H = np.einsum("nmi,nmj->nij", mc, pc)  # Σ m pᵀ
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.swapaxes(Vt, -1, -2) @ np.swapaxes(U, -1, -2)))
    d = np.where(d == 0, 1.0, d)
    S = np.zeros((len(p), 3, 3))
    S[:, 0, 0] = 1.0
    S[:, 1, 1] = 1.0
    S[:, 2, 2] = d  # reflection correction
    rot = np.swapaxes(Vt, -1, -2) @ S @ np.swapaxes(U, -1, -2)
    rot[~ok] = np.eye(3)
    t = p_bar - np.einsum("nij,nj->ni", rot, m_bar)
    t[~ok] = 0.0
    fitted = np.einsum("nij,mj->nmi", rot, m) + t[:, None]
    residuals = np.where(w, np.linalg.norm(fitted - p0, axis=-1), np.nan)
    return matrix_to_quat(rot), t, residuals, ok
