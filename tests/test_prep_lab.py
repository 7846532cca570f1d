"""The preprocessing stages against the synthetic lab's ground truth (tptraj.sim)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from schemas.demos import TrajectoryRow
from schemas.params.prep import AlignParams, AugmentParams, FilterParams
from schemas.prep_reports import AlignReport, FilterReport
from schemas.truth import TruthDemoRow, TruthWarpRow
from tptraj import io
from tptraj.data import DemoSet
from tptraj.prep.align import align_demos, choose_reference, gripper_speed
from tptraj.prep.augment import augment_demos
from tptraj.prep.dtw import admissible, check_path, dtw
from tptraj.prep.normalise import normalise_demos
from tptraj.prep.outliers import filter_demos, flagged_from_report


def test_filter_catches_the_injected_faults(lab_demos) -> None:
    """Recall ≥ 90 % of the simulator's faulty demos (glitches exist only in the recordings,
    so this runs on perception's output); the outlier rule drops ≤ 1 clean demo per task."""
    demos = DemoSet.read(lab_demos.demos)
    truth = io.read_table(lab_demos.truth / "demos.parquet", TruthDemoRow)
    flagged = flagged_from_report(lab_demos.perception)
    _, report = filter_demos(demos, flagged, FilterParams(), np.random.default_rng(0))
    FilterReport.model_validate(report)
    faulty = set(truth.loc[truth["faulty"], "demo_id"])
    assert len(faulty) >= 9  # the default lab injects 10 % per task
    dropped = {d["demo_id"]: d["reason"] for d in report["dropped"]}
    recall = len(faulty & set(dropped)) / len(faulty)
    assert recall >= 0.9, sorted(faulty - set(dropped))
    clean_outliers = pd.Series(
        [d for d, r in dropped.items() if r == "outlier" and d not in faulty], dtype=object
    )
    task_of = truth.set_index("demo_id")["task"]
    per_task = clean_outliers.map(task_of).value_counts()
    assert (per_task <= 1).all(), per_task.to_dict()
    # every faulty demo that perception did not flag is caught by the 3σ rule itself
    assert {d for d in faulty - set(flagged)} <= {d for d, r in dropped.items() if r == "outlier"}


def test_dtw_recovers_the_true_time_warp(small_lab) -> None:
    """On the true trajectories, against the truth phase: per demo the mean |j − j_true| ≤ 4
    steps, over all demos ≤ 2 steps (0.16 s at 12.5 Hz) and under half the error of the
    linear time map. (Single steps can be far off inside holds: zero speed carries no
    timing, so the max is not bounded.)"""
    traj = io.read_table(small_lab.truth / "trajectories.parquet", TrajectoryRow)
    warp = io.read_table(small_lab.truth / "warp.parquet", TruthWarpRow)
    demos = io.read_table(small_lab.truth / "demos.parquet", TruthDemoRow)
    groups = dict(tuple(traj.groupby("demo_id")))
    phases = {k: v.sort_values("frame")["phase"].to_numpy() for k, v in warp.groupby("demo_id")}

    def speed(d: str) -> np.ndarray:
        g = groups[d]
        return gripper_speed(g[["x", "y", "z"]].to_numpy(), g["t"].to_numpy(), "per_duration")

    errors, linear = [], []
    for _, rows in demos.groupby("task"):
        ref = choose_reference(rows.rename(columns={"n_frames": "n_steps"}))
        n = len(phases[ref])
        for demo_id in rows["demo_id"]:
            m = len(phases[demo_id])
            assert admissible(n, m)
            _, ii, jj = dtw(speed(ref), speed(str(demo_id)))
            check_path(ii, jj, n, m)
            j_mean = np.bincount(ii, weights=jj, minlength=n) / np.bincount(ii, minlength=n)
            j_true = np.interp(phases[ref], phases[demo_id], np.arange(m))
            err = np.abs(j_mean - j_true).mean()
            assert err <= 4.0, (demo_id, err)
            errors.append(err)
            linear.append(np.abs(np.arange(n) * (m - 1) / (n - 1) - j_true).mean())
    assert np.mean(errors) <= 2.0
    assert np.mean(errors) < 0.5 * np.mean(linear)


def test_preprocessing_chain_on_the_lab(lab_demos, tmp_path: Path) -> None:
    """filter → align → normalise → augment on perception's output: counts add up, every
    artifact satisfies its contract, every demo is accounted for."""
    demos = DemoSet.read(lab_demos.demos)
    flagged = flagged_from_report(lab_demos.perception)
    filtered, f_report = filter_demos(demos, flagged, FilterParams(), np.random.default_rng(0))
    aligned, a_report = align_demos(filtered, AlignParams())
    AlignReport.model_validate(a_report)
    assert a_report["n_input"] == f_report["n_kept"]
    assert a_report["n_aligned"] + a_report["n_dropped"] == len(filtered)
    for task, info in a_report["tasks"].items():
        lengths = aligned.index.loc[aligned.index["task"] == task, "n_steps"]
        assert (lengths == info["n_steps"]).all()
        assert filtered.index.set_index("demo_id").at[info["reference"], "split"] == "train"
    normalised, stats = normalise_demos(aligned)
    augmented = augment_demos(
        normalised, AugmentParams(copies=2), lab_demos.up_axis, np.random.default_rng(0)
    )
    n_train = int((normalised.index["split"] == "train").sum())
    assert len(augmented) == 3 * n_train
    copies = augmented.index[augmented.index["source"] == "augment"]
    assert set(copies["source_demo"]) == set(normalised.split("train").demo_ids)
    assert stats == normalised.stats == augmented.stats
    for name, out in (
        ("filtered", filtered),
        ("aligned", aligned),
        ("normalised", normalised),
        ("augmented", augmented),
    ):
        out.write(tmp_path / name)  # validates every table against its contract
        assert len(DemoSet.read(tmp_path / name)) == len(out)
