"""Metrics against hand-computed values."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from pydantic import ValidationError

from schemas.eval import MetricsFile
from tptraj.data import DemoSet, trajectories_frame
from tptraj.diagnostics import timing_and_path
from tptraj.geometry import ndq, quat_about_axis
from tptraj.metrics import (
    ade,
    ade_table,
    evaluate_models,
    score_demos,
    scoreboard,
    summarise,
    trajectory_metrics,
)


def test_ndq_of_opposite_sign_is_zero_and_hand_values() -> None:
    q = quat_about_axis(np.array([0.0, 0.0, 1.0]), 0.8)
    assert ndq(q, -q) == pytest.approx(0.0)
    # 90° apart about z: ‖q̂ − q‖ = 2 sin(π/8)
    a, b = quat_about_axis(np.array([0.0, 0.0, 1.0]), np.array([0.0, np.pi / 2]))
    assert ndq(a, b) == pytest.approx(2 * np.sin(np.pi / 8))


def test_ade_identical_and_hand_case() -> None:
    p = np.random.default_rng(0).normal(size=(6, 3))
    assert ade(p, p) == 0.0
    shifted = p + np.array([3.0, 4.0, 0.0])
    assert ade(shifted, p) == pytest.approx(5.0)
    with pytest.raises(ValueError, match=r"\(T, 3\)"):
        ade(p[:, :2], p[:, :2])


def _poses(p: np.ndarray) -> np.ndarray:
    return np.concatenate([p, np.tile([0.0, 0.0, 0.0, 1.0], (len(p), 1))], axis=1)


def test_timing_and_path_separates_a_late_prediction_from_an_offset_one() -> None:
    t = np.arange(50, dtype=np.float64)
    truth = np.stack([10.0 * t, np.zeros(50), np.zeros(50)], axis=1)  # 10 mm per step along x
    late = np.vstack([truth[:3], truth[:-3]])  # the same path, three steps behind
    got = timing_and_path(late, truth)
    assert got["path_mm"] == 0.0  # every predicted point lies on the true path
    assert np.isclose(got["ade_mm"], 30.0 * 47 / 50)  # 30 mm behind, after its 3 first steps
    assert np.isclose(got["along_mm"], got["ade_mm"]) and got["cross_mm"] == 0.0
    beside = truth + np.array([0.0, 5.0, 0.0])  # on time, 5 mm to the side
    got = timing_and_path(beside, truth)
    assert np.isclose(got["path_mm"], 5.0) and np.isclose(got["cross_mm"], 5.0)
    assert got["along_mm"] == 0.0
    still = np.zeros((4, 3))  # the truth never moves: no direction to split along
    assert np.isnan(timing_and_path(still + 1.0, still)["along_mm"])
    with pytest.raises(ValueError, match=r"\(T ≥ 2, 3\)"):
        timing_and_path(np.zeros((5, 3)), np.zeros((4, 3)))


def test_trajectory_metrics_start_end_and_na_orientation() -> None:
    truth = _poses(np.zeros((3, 3)))
    pred = _poses(np.array([[1.0, 0, 0], [0, 2.0, 0], [0, 0, 6.0]]))
    m = trajectory_metrics(pred, truth, has_orientation=False)
    assert m == {"ade_mm": pytest.approx(3.0), "start_mm": 1.0, "end_mm": 6.0, "ndq": None}
    pred[:, 3:] = -pred[:, 3:]
    assert trajectory_metrics(pred, truth, has_orientation=True)["ndq"] == pytest.approx(0.0)


def test_score_summarise_and_scoreboard() -> None:
    index = pd.DataFrame(
        [
            dict(
                demo_id=d,
                task=t,
                n_steps=2,
                split="test",
                source="s",
                source_demo=d,
                has_orientation=o,
            )
            for d, t, o in [("a", "push", False), ("b", "push", False), ("c", "reach", True)]
        ]
    )
    scenes = pd.DataFrame(
        [
            dict(
                demo_id=d,
                individual="o1",
                object_type="o",
                x=0.0,
                y=0.0,
                z=0.0,
                qx=0.0,
                qy=0.0,
                qz=0.0,
                qw=1.0,
                has_orientation=True,
                fit_rms_mm=0.0,
                n_markers=3,
                n_frames=1,
            )
            for d in "abc"
        ]
    )
    truth_p = np.zeros((3, 2, 7))
    truth_p[..., 6] = 1.0
    truth = DemoSet(index, scenes, trajectories_frame(list("abc"), truth_p, 12.5))
    pred_p = truth_p.copy()
    pred_p[0, :, 0] = 2.0  # a: 2 mm everywhere
    pred_p[1, :, 0] = 4.0  # b: 4 mm
    per_demo = score_demos(trajectories_frame(list("abc"), pred_p, 12.5), truth)
    s = summarise(per_demo)
    assert s["tasks"]["push"]["ade_mm"] == pytest.approx(3.0)
    assert s["tasks"]["push"]["ade_mm_std"] == pytest.approx(1.0)
    assert s["tasks"]["push"]["ndq"] is None  # n/a, never 0
    assert s["tasks"]["reach"]["ndq"] == pytest.approx(0.0)
    assert s["all"]["ade_mm"] == pytest.approx(2.0)
    metrics = {"models": {"m": {**s, "fit_s": None, "infer_ms_per_traj": 0.5}}}
    board = scoreboard(metrics)
    assert "3.0±1.0 / n/a" in board and "0.0±0.0 / 0.000" in board
    assert set(ade_table(metrics)["task"]) == {"all", "push", "reach"}
    with pytest.raises(ValueError, match="no rows for test demo 'c'"):
        score_demos(trajectories_frame(list("ab"), pred_p[:2], 12.5), truth)

    class Fixed:
        def predict(self, scenes: DemoSet) -> pd.DataFrame:
            return trajectories_frame(list("abc"), pred_p, 12.5)

    times = {"m": {"total": 1.5, "tasks": {"push": 1.0}}}
    _, full = evaluate_models({"m": Fixed()}, truth.without_trajectories(), truth, times)
    checked = MetricsFile.model_validate(full)  # what evaluate writes as eval/metrics.json
    assert checked.models["m"].fit_s == 1.5 and checked.models["m"].tasks["push"].fit_s == 1.0
    assert checked.models["m"].tasks["reach"].fit_s is None
    assert checked.models["m"].tasks["push"].ndq is None
    with pytest.raises(ValidationError, match="extra"):
        MetricsFile.model_validate({"models": {"m": {**full["models"]["m"], "extra": 1}}})
