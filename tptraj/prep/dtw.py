"""Dynamic time warping with the Sakoe–Chiba symmetric P=1 step pattern (thesis §3.3.2).

Local cost d(i, j) = |a_i − b_j| between two 1-D series (the gripper speeds of a reference,
index i < N, and of a demo, index j < M). The warping path starts at (0, 0), ends at
(N−1, M−1), is monotone, and is built from three macro-steps, each with its intermediate
point and symmetric weights (Sakoe & Chiba 1978, P = 1):

    (i−1, j−2) → (i, j−1) → (i, j)    weights 2·d(i, j−1) + d(i, j)     slope ½ in i/j
    (i−1, j−1) → (i, j)               weight  2·d(i, j)                 slope 1
    (i−2, j−1) → (i−1, j) → (i, j)    weights 2·d(i−1, j) + d(i, j)     slope 2

so every local slope of the path lies between ½ and 2: a path can never run more than one
step horizontally or vertically in a row. This is a *local* constraint, not a global Itakura
band (which still admits long horizontal runs inside the parallelogram). The start cell has
weight 2, so the weights along any admissible path add up to N + M and `cost / (N + M)` is a
weighted mean of |a_i − b_j|.

An admissible path exists iff (M − 1) ≤ 2 (N − 1) and (N − 1) ≤ 2 (M − 1): the *duration*
ratio max(N−1, M−1) / min(N−1, M−1) must not exceed 2. Otherwise `dtw` raises
`DTWRatioError`.

The kernel is compiled with numba (`cache=True`); `dtw_numpy` is the same recurrence,
row-vectorised with plain numpy (each row only depends on the two rows above it), kept as the
reference implementation for tests and `benchmarks/dtw.py`.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

MAX_RATIO = 2.0

# back-pointers stored per cell
_FROM_HALF = 0  # from (i−1, j−2)
_FROM_DIAG = 1  # from (i−1, j−1)
_FROM_TWO = 2  # from (i−2, j−1)


class DTWRatioError(ValueError):
    """The two series' durations differ by more than a factor 2: no path obeys the slopes."""


def duration_ratio(n: int, m: int) -> float:
    """max(n−1, m−1) / min(n−1, m−1): the ratio the slope constraint limits to ≤ 2."""
    if n < 1 or m < 1:
        raise ValueError(f"duration_ratio: lengths must be ≥ 1, got n={n}, m={m}")
    lo, hi = min(n, m) - 1, max(n, m) - 1
    if lo == 0:
        return 1.0 if hi == 0 else float("inf")
    return hi / lo


def admissible(n: int, m: int) -> bool:
    """Whether an (n, m) pair has a path under the symmetric P=1 slope constraint."""
    return (m - 1) <= 2 * (n - 1) and (n - 1) <= 2 * (m - 1)


def _check(a: ArrayLike, b: ArrayLike) -> tuple[FloatArray, FloatArray]:
    a = np.ascontiguousarray(a, dtype=np.float64)
    b = np.ascontiguousarray(b, dtype=np.float64)
    if a.ndim != 1 or b.ndim != 1 or len(a) == 0 or len(b) == 0:
        raise ValueError(
            f"dtw: expected two non-empty 1-D series, got shapes {a.shape} and {b.shape}"
        )
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError("dtw: series must be finite")
    n, m = len(a), len(b)
    if not admissible(n, m):
        raise DTWRatioError(
            f"dtw: reference length {n} and demo length {m} have duration ratio "
            f"{duration_ratio(n, m):.3f} > {MAX_RATIO:g}; the slope constraint [½, 2] admits no "
            "path (drop the demo or resample it first: align.on_ratio)"
        )
    return a, b


@njit(cache=True)
def _accumulate_nb(a: FloatArray, b: FloatArray) -> tuple[FloatArray, NDArray[np.int8]]:
    n, m = len(a), len(b)
    g = np.full((n, m), np.inf)
    back = np.full((n, m), -1, np.int8)
    g[0, 0] = 2.0 * abs(a[0] - b[0])
    for i in range(1, n):
        # cells that can lie on an admissible path (reachable from the start, reaching the end)
        lo = max(1, (i + 1) // 2, (m - 1) - 2 * (n - 1 - i))
        hi = min(2 * i, (m - 1) - ((n - i) // 2))
        ai = a[i]
        for j in range(lo, hi + 1):
            dij = abs(ai - b[j])
            best = g[i - 1, j - 1] + 2.0 * dij
            arg = _FROM_DIAG
            if j >= 2:
                c = g[i - 1, j - 2] + 2.0 * abs(ai - b[j - 1]) + dij
                if c < best:
                    best = c
                    arg = _FROM_HALF
            if i >= 2:
                c = g[i - 2, j - 1] + 2.0 * abs(a[i - 1] - b[j]) + dij
                if c < best:
                    best = c
                    arg = _FROM_TWO
            g[i, j] = best
            back[i, j] = arg
    return g, back


@njit(cache=True)
def _backtrack_nb(back: NDArray[np.int8]) -> tuple[IntArray, IntArray]:
    n, m = back.shape
    ii = np.empty(n + m, np.int64)
    jj = np.empty(n + m, np.int64)
    i, j, k = n - 1, m - 1, 0
    ii[0], jj[0] = i, j
    while i > 0 or j > 0:
        s = back[i, j]
        if s == _FROM_DIAG:
            i, j = i - 1, j - 1
        elif s == _FROM_HALF:
            k += 1
            ii[k], jj[k] = i, j - 1
            i, j = i - 1, j - 2
        else:
            k += 1
            ii[k], jj[k] = i - 1, j
            i, j = i - 2, j - 1
        k += 1
        ii[k], jj[k] = i, j
    return ii[k::-1].copy(), jj[k::-1].copy()


def dtw(a: ArrayLike, b: ArrayLike) -> tuple[float, IntArray, IntArray]:
    """Optimal symmetric-P1 warping of `b` (M,) onto `a` (N,) (numba kernel).

    Returns (cost, ii, jj): the accumulated weighted cost (divide by N + M for the mean) and
    the path's points (K,) each, ii indexing `a`, jj indexing `b`, from (0, 0) to (N−1, M−1).
    Raises DTWRatioError when the durations differ by more than a factor 2.
    """
    a_, b_ = _check(a, b)
    g, back = _accumulate_nb(a_, b_)
    ii, jj = _backtrack_nb(back)
    return float(g[-1, -1]), ii, jj


def dtw_numpy(a: ArrayLike, b: ArrayLike) -> tuple[float, IntArray, IntArray]:
    """The same recurrence as `dtw` in plain numpy (rows vectorised) and a Python backtrack."""
    a_, b_ = _check(a, b)
    n, m = len(a_), len(b_)
    g = np.full((n, m), np.inf)
    back = np.full((n, m), -1, np.int8)
    g[0, 0] = 2.0 * abs(a_[0] - b_[0])
    inf_col = np.array([np.inf])
    for i in range(1, n):
        d = np.abs(a_[i] - b_)
        diag = np.concatenate([inf_col, g[i - 1, :-1]]) + 2.0 * d
        half = (
            np.concatenate([inf_col, inf_col, g[i - 1, :-2]])[:m]
            + 2.0 * np.concatenate([inf_col, d[:-1]])
            + d
        )
        if i >= 2:
            two = np.concatenate([inf_col, g[i - 2, :-1]]) + 2.0 * np.abs(a_[i - 1] - b_) + d
        else:
            two = np.full(m, np.inf)
        # ties go to the diagonal, as in the numba kernel
        arg = np.where(half < diag, _FROM_HALF, _FROM_DIAG)
        best = np.minimum(half, diag)
        arg = np.where(two < best, _FROM_TWO, arg)
        best = np.minimum(best, two)
        best[0] = np.inf
        g[i] = best
        back[i] = np.where(np.isfinite(best), arg, -1)
    if not np.isfinite(g[-1, -1]):
        raise DTWRatioError(f"dtw_numpy: no admissible path for lengths {n}, {m}")
    path_i, path_j = [n - 1], [m - 1]
    i, j = n - 1, m - 1
    while i > 0 or j > 0:
        s = back[i, j]
        if s == _FROM_HALF:
            path_i.append(i)
            path_j.append(j - 1)
            i, j = i - 1, j - 2
        elif s == _FROM_TWO:
            path_i.append(i - 1)
            path_j.append(j)
            i, j = i - 2, j - 1
        else:
            i, j = i - 1, j - 1
        path_i.append(i)
        path_j.append(j)
    return float(g[-1, -1]), np.asarray(path_i[::-1]), np.asarray(path_j[::-1])


def path_cost(a: ArrayLike, b: ArrayLike, ii: ArrayLike, jj: ArrayLike) -> float:
    """Weighted symmetric cost of a path (K,) of points (ii, jj), as the step pattern weighs it.

    The start costs 2·d; every later point costs d times the number of coordinates that
    advanced to reach it (2 after a diagonal move, 1 after a straight one), which reproduces
    the P=1 weights 2·d(mid) + d(end) and 2·d(diag).
    """
    a_ = np.asarray(a, dtype=np.float64)
    b_ = np.asarray(b, dtype=np.float64)
    ii_ = np.asarray(ii)
    jj_ = np.asarray(jj)
    d = np.abs(a_[ii_] - b_[jj_])
    w = np.concatenate([[2], np.diff(ii_) + np.diff(jj_)])
    return float(np.sum(w * d))


def check_path(ii: ArrayLike, jj: ArrayLike, n: int, m: int) -> None:
    """Raise ValueError unless (ii, jj) is an admissible symmetric-P1 path for an (n, m) grid:
    endpoints matched, unit monotone moves, no two non-diagonal moves in a row."""
    ii_ = np.asarray(ii, dtype=np.int64)
    jj_ = np.asarray(jj, dtype=np.int64)
    if len(ii_) == 0 or len(ii_) != len(jj_):
        raise ValueError(f"path: expected equal non-empty index arrays, got {len(ii_)}, {len(jj_)}")
    if (ii_[0], jj_[0]) != (0, 0) or (ii_[-1], jj_[-1]) != (n - 1, m - 1):
        raise ValueError(
            f"path: expected endpoints (0, 0) and ({n - 1}, {m - 1}), got "
            f"({ii_[0]}, {jj_[0]}) and ({ii_[-1]}, {jj_[-1]})"
        )
    di, dj = np.diff(ii_), np.diff(jj_)
    moves = set(zip(di.tolist(), dj.tolist(), strict=True))
    if not moves <= {(1, 1), (1, 0), (0, 1)}:
        raise ValueError(f"path: expected moves (1,1), (1,0), (0,1) only, got {sorted(moves)}")
    straight = (di + dj) == 1
    # each macro-step is a diagonal move optionally followed by one straight move, so a
    # straight move must follow a diagonal one: never first, never two in a row
    if len(straight) and straight[0]:
        raise ValueError("path: the first move out of (0, 0) is not diagonal")
    twice = straight[1:] & straight[:-1]
    if np.any(twice):
        k = int(np.flatnonzero(twice)[0]) + 2
        raise ValueError(
            f"path: two non-diagonal moves in a row ending at point {k} "
            f"({ii_[k]}, {jj_[k]}): local slope outside [½, 2]"
        )
