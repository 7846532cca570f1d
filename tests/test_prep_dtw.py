"""DTW (Sakoe–Chiba symmetric P=1): optimality, slope/endpoint rules, refusal, warp recovery."""

from __future__ import annotations

import numpy as np
import pytest

from tptraj.prep.align import gripper_speed
from tptraj.prep.dtw import (
    DTWRatioError,
    admissible,
    check_path,
    dtw,
    dtw_numpy,
    duration_ratio,
    path_cost,
)

from .test_prep_synth import make_demos


def brute_force(a: np.ndarray, b: np.ndarray) -> float:
    """Minimum cost over every admissible path, enumerated macro-step by macro-step."""
    n, m = len(a), len(b)

    def d(i: int, j: int) -> float:
        return abs(a[i] - b[j])

    best = np.inf

    def walk(i: int, j: int, cost: float) -> None:
        nonlocal best
        if (i, j) == (n - 1, m - 1):
            best = min(best, cost)
            return
        if i + 1 < n and j + 1 < m:
            walk(i + 1, j + 1, cost + 2 * d(i + 1, j + 1))
        if i + 1 < n and j + 2 < m:
            walk(i + 1, j + 2, cost + 2 * d(i + 1, j + 1) + d(i + 1, j + 2))
        if i + 2 < n and j + 1 < m:
            walk(i + 2, j + 1, cost + 2 * d(i + 1, j + 1) + d(i + 2, j + 1))

    walk(0, 0, 2 * d(0, 0))
    return best


def test_optimum_equals_brute_force_on_tiny_inputs() -> None:
    rng = np.random.default_rng(7)
    checked = 0
    for n in range(1, 9):
        for m in range(1, 9):
            if not admissible(n, m):
                assert brute_force(np.zeros(n), np.zeros(m)) == np.inf
                continue
            for _ in range(3):
                a, b = rng.normal(size=n), rng.integers(0, 3, size=m).astype(float)
                cost, ii, jj = dtw(a, b)
                assert cost == pytest.approx(brute_force(a, b), abs=1e-12)
                assert path_cost(a, b, ii, jj) == pytest.approx(cost, abs=1e-12)
                checked += 1
    assert checked > 80


def test_numba_and_numpy_agree_and_paths_obey_the_rules() -> None:
    rng = np.random.default_rng(3)
    for _ in range(150):
        n = int(rng.integers(2, 60))
        m = int(rng.integers(max(1, (n + 1) // 2), 2 * n))
        if not admissible(n, m):
            continue
        a, b = rng.normal(size=n), rng.normal(size=m)
        cost, ii, jj = dtw(a, b)
        cost_np, ii_np, jj_np = dtw_numpy(a, b)
        assert cost == pytest.approx(cost_np, rel=1e-12)
        np.testing.assert_array_equal(ii, ii_np)
        np.testing.assert_array_equal(jj, jj_np)
        check_path(ii, jj, n, m)
        # the slope rule, stated directly: no two consecutive straight moves, and every
        # reference step and demo step is visited
        straight = (np.diff(ii) + np.diff(jj)) == 1
        assert not np.any(straight[1:] & straight[:-1])
        assert set(ii.tolist()) == set(range(n)) and set(jj.tolist()) == set(range(m))


def test_check_path_rejects_bad_paths() -> None:
    with pytest.raises(ValueError, match="endpoints"):
        check_path([0, 1], [0, 1], 3, 3)
    with pytest.raises(ValueError, match="two non-diagonal moves"):
        check_path([0, 1, 2, 2, 2, 3], [0, 1, 1, 2, 3, 4], 4, 5)
    with pytest.raises(ValueError, match="first move"):
        check_path([0, 0, 1], [0, 1, 2], 2, 3)


def test_self_alignment_is_the_identity(rng: np.random.Generator) -> None:
    demos, _ = make_demos(rng, {"a": 3})
    assert demos.trajectories is not None
    for _, traj in demos.trajectories.groupby("demo_id"):
        v = gripper_speed(traj[["x", "y", "z"]].to_numpy(), traj["t"].to_numpy())
        # plateaus (zero speed at both ends) make many paths cost 0: still the diagonal
        v = np.concatenate([np.zeros(5), v, np.zeros(5)])
        cost, ii, jj = dtw(v, v)
        assert cost == 0.0
        np.testing.assert_array_equal(ii, np.arange(len(v)))
        np.testing.assert_array_equal(jj, np.arange(len(v)))


def test_ratio_above_two_is_refused_with_a_clear_message() -> None:
    a = np.zeros(11)
    dtw(a, np.zeros(21))  # duration ratio exactly 2: admissible
    assert duration_ratio(11, 22) == pytest.approx(2.1)
    with pytest.raises(
        DTWRatioError,
        match=r"reference length 11 and demo length 22 have "
        r"duration ratio 2\.100 > 2",
    ):
        dtw(a, np.zeros(22))
    with pytest.raises(DTWRatioError, match="duration ratio"):
        dtw(np.zeros(22), a)
    with pytest.raises(DTWRatioError):
        dtw_numpy(a, np.zeros(22))


def test_recovered_warp_matches_the_true_warp() -> None:
    """On the synthetic builder the true map is φ_ref(i) = φ_demo(j). Speed-based DTW cannot
    be exact (the warp itself reshapes the speed profile), so the tolerance is: per demo a
    mean error ≤ 3 steps and a max ≤ 8 steps (at 12.5 Hz: 0.24 s, 0.64 s, demos of 60–100
    steps), and over all demos less than half the error of the linear time map."""
    demos, phases = make_demos(np.random.default_rng(11), {"a": 8}, n_range=(60, 100), noise_mm=0.0)
    assert demos.trajectories is not None
    groups = dict(tuple(demos.trajectories.groupby("demo_id")))
    ref_id = "a_000"

    def speed(d: str) -> np.ndarray:
        return gripper_speed(
            groups[d][["x", "y", "z"]].to_numpy(), groups[d]["t"].to_numpy(), "per_duration"
        )

    errors, linear_errors = [], []
    n = len(phases[ref_id])
    for demo_id in demos.demo_ids[1:]:
        m = len(phases[demo_id])
        assert admissible(n, m)
        _, ii, jj = dtw(speed(ref_id), speed(demo_id))
        j_mean = np.bincount(ii, weights=jj, minlength=n) / np.bincount(ii, minlength=n)
        j_true = np.interp(phases[ref_id], phases[demo_id], np.arange(m))
        err = np.abs(j_mean - j_true)
        assert err.mean() <= 3.0, (demo_id, err.mean())
        assert err.max() <= 8.0, (demo_id, err.max())
        errors.append(err.mean())
        linear_errors.append(np.abs(np.arange(n) * (m - 1) / (n - 1) - j_true).mean())
    assert np.mean(errors) < 0.5 * np.mean(linear_errors)
