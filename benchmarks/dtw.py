"""Benchmark: DTW-align 90 demos of 150–300 steps to their task references.

Three tasks × 30 demos; each demo's speed profile is its task's multi-peak profile under a
random smooth time warp; per task the reference is the median-length demo. Times the numba
kernel (`tptraj.prep.dtw.dtw`, after JIT warm-up, best of several runs) and the plain
numpy implementation (`dtw_numpy`) on the same inputs in the same run, checks that both
give the same paths, and prints the ratio. Goal: ≤ 30 ms for the 90 demos.

    python benchmarks/dtw.py [--repeats 7]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from tptraj.cli import positive_int
from tptraj.prep.dtw import dtw, dtw_numpy

GOAL_MS = 30.0


def speed_profile(n: int, peaks: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A speed series (n,) with bell-shaped peaks at canonical phases `peaks`, warped."""
    u = np.linspace(0.0, 1.0, n)
    w = 1.0 + 0.4 * np.sin(2 * np.pi * (u * rng.uniform(0.5, 1.5) + rng.uniform()))
    phase = np.concatenate([[0.0], np.cumsum(w[:-1])])
    phase /= phase[-1]
    v = sum(np.exp(-0.5 * ((phase - c) / 0.05) ** 2) for c in peaks)
    return 300.0 * np.asarray(v) + rng.normal(0.0, 5.0, n)


def make_pairs(seed: int = 0) -> Pairs:
    rng = np.random.default_rng(seed)
    pairs: Pairs = []
    for _ in range(3):
        peaks = np.sort(rng.uniform(0.1, 0.9, 3))
        series = [speed_profile(int(rng.integers(150, 301)), peaks, rng) for _ in range(30)]
        order = np.argsort([len(s) for s in series], kind="stable")
        ref = series[order[(len(series) - 1) // 2]]
        pairs += [(ref, s) for s in series]
    return pairs


Pairs = list[tuple[np.ndarray, np.ndarray]]
Aligner = Callable[[np.ndarray, np.ndarray], Any]


def run_all(fn: Aligner, pairs: Pairs) -> list[Any]:
    return [fn(a, b) for a, b in pairs]


def best_ms(fn: Aligner, pairs: Pairs, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        run_all(fn, pairs)
        best = min(best, time.perf_counter() - t0)
    return 1e3 * best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=positive_int, default=7)
    args = parser.parse_args()
    pairs = make_pairs()
    cells = sum(len(a) * len(b) for a, b in pairs)
    t0 = time.perf_counter()
    dtw(*pairs[0])  # JIT compile or load from the numba cache
    warm_ms = 1e3 * (time.perf_counter() - t0)
    fast = best_ms(dtw, pairs, args.repeats)
    slow = best_ms(dtw_numpy, pairs, max(1, args.repeats // 3))
    for (a, b), (c1, i1, j1), (c2, i2, j2) in zip(
        pairs, run_all(dtw, pairs), run_all(dtw_numpy, pairs), strict=True
    ):
        assert np.isclose(c1, c2) and np.array_equal(i1, i2) and np.array_equal(j1, j2), (
            f"numba and numpy disagree on a pair of lengths {len(a)}, {len(b)}"
        )
    lengths = [len(b) for _, b in pairs]
    print(
        f"{len(pairs)} demos, lengths {min(lengths)}–{max(lengths)} steps, "
        f"{cells / 1e6:.2f} M grid cells"
    )
    print(f"first call (JIT compile / cache load): {warm_ms:8.1f} ms")
    print(
        f"numba  dtw      (best of {args.repeats}): {fast:8.2f} ms  "
        f"({1e6 * fast / cells:.2f} ns/cell)"
    )
    print(f"numpy  dtw_numpy (best of {max(1, args.repeats // 3)}): {slow:8.2f} ms")
    print(f"speed-up numba / numpy: {slow / fast:6.1f}x")
    print(f"goal ≤ {GOAL_MS:.0f} ms for the 90 demos: {'met' if fast <= GOAL_MS else 'NOT met'}")


if __name__ == "__main__":
    main()
