"""filter: iterated 3σ outliers, sanity rules, split assignment, report counts."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from schemas.params.prep import FilterParams, SplitWeights
from schemas.prep_reports import FilterReport
from tptraj.data import DemoSet
from tptraj.prep.outliers import (
    filter_demos,
    flagged_from_report,
    iterated_outliers,
    split_counts,
    z_scores,
)

from .test_prep_synth import make_demos


def shift_start(demos: DemoSet, demo_id: str, offset: np.ndarray) -> DemoSet:
    """Move the first `k` steps of a demo (a wrong start) by `offset` (3,) mm."""
    assert demos.trajectories is not None
    traj = demos.trajectories.copy()
    rows = (traj["demo_id"] == demo_id) & (traj["step"] < 3)
    traj.loc[rows, ["x", "y", "z"]] += offset
    return replace(demos, trajectories=traj)


def test_masked_outlier_is_found_only_by_the_second_pass(rng: np.random.Generator) -> None:
    demos, _ = make_demos(rng, {"a": 20})
    demos = shift_start(demos, "a_003", np.array([1000.0, 0, 0]))  # gross
    demos = shift_start(demos, "a_007", np.array([25.0, 0, 0]))  # masked by the gross one
    kept, report = filter_demos(demos, {}, FilterParams(), np.random.default_rng(0))
    FilterReport.model_validate(report)
    drops = {d["demo_id"]: d for d in report["dropped"]}
    assert set(drops) == {"a_003", "a_007"}
    assert drops["a_003"]["pass"] == 1 and drops["a_007"]["pass"] == 2
    # in the first pass the gross outlier's σ hid the milder one
    assert abs(drops["a_007"]["z_start"][0]) > 3 and drops["a_003"]["z_start"][0] > 3
    assert report["tasks"]["a"]["n_passes"] == 2
    assert len(kept) == 18 and "a_007" not in kept.demo_ids

    # a single pass (what a non-iterated rule would do) misses a_007
    traj = demos.trajectories
    assert traj is not None
    starts = traj.groupby("demo_id")[["x", "y", "z"]].first().to_numpy()
    ends = traj.groupby("demo_id")[["x", "y", "z"]].last().to_numpy()
    first_pass = [f for f in iterated_outliers(starts, ends, FilterParams()) if f[1] == 1]
    assert [f[0] for f in first_pass] == [3]


def test_per_axis_criterion_finds_the_same_outlier(rng: np.random.Generator) -> None:
    demos, _ = make_demos(rng, {"a": 20})
    demos = shift_start(demos, "a_005", np.array([0.0, 0.0, -600.0]))
    for params, n_z in (
        (FilterParams(criterion="euclidean"), 1),
        (FilterParams(criterion="per_axis"), 3),
    ):
        _, report = filter_demos(demos, {}, params, np.random.default_rng(0))
        assert [d["demo_id"] for d in report["dropped"]] == ["a_005"]
        assert len(report["dropped"][0]["z_start"]) == n_z


def test_leave_one_out_finds_a_lone_outlier_among_ten(rng: np.random.Generator) -> None:
    """Scored with itself included, one outlier among n = 10 reaches at most √(n−1) = 3 σ."""
    demos, _ = make_demos(rng, {"a": 10})
    demos = shift_start(demos, "a_004", np.array([5000.0, 0.0, 0.0]))
    _, report = filter_demos(demos, {}, FilterParams(), np.random.default_rng(0))
    assert [d["demo_id"] for d in report["dropped"]] == ["a_004"]
    for params in (
        FilterParams(criterion="euclidean", leave_one_out=False),
        FilterParams(criterion="per_axis", leave_one_out=False),
    ):
        _, report = filter_demos(demos, {}, params, np.random.default_rng(0))
        assert report["dropped"] == []
        traj = demos.trajectories
        assert traj is not None
        starts = traj.groupby("demo_id")[["x", "y", "z"]].first().to_numpy()
        assert np.abs(z_scores(starts, params.criterion, 1.0, leave_one_out=False)).max() <= 3.0


def test_clean_tasks_lose_at_most_one_demo(rng: np.random.Generator) -> None:
    demos, _ = make_demos(rng, {"a": 40, "b": 40})
    _, report = filter_demos(demos, {}, FilterParams(), np.random.default_rng(0))
    for task in ("a", "b"):
        assert report["tasks"][task]["dropped"]["outlier"] <= 1


def test_sanity_rules_and_report_counts_add_up(rng: np.random.Generator) -> None:
    demos, _ = make_demos(rng, {"a": 12, "b": 9}, n_range=(8, 40))
    idx = demos.index
    short = idx.loc[idx["n_steps"] < 10, "demo_id"].tolist()
    victim = idx.loc[(idx["n_steps"] >= 10) & (idx["task"] == "b"), "demo_id"].iloc[0]
    flagged = flagged_from_report(
        {
            "flagged": [
                {"demo_id": victim, "reason": "tracker gap 40 frames"},
                {"demo_id": "zzz", "reason": "x"},
            ]
        }
    )
    kept, report = filter_demos(demos, flagged, FilterParams(), np.random.default_rng(0))
    checked = FilterReport.model_validate(report)
    reasons = {d["demo_id"]: d["reason"] for d in report["dropped"]}
    assert short and all(reasons[d] == "too_short" for d in short)
    assert reasons[victim] == "flagged_upstream"
    assert "tracker gap" in next(d["detail"] for d in report["dropped"] if d["demo_id"] == victim)
    assert checked.dropped_by_reason["too_short"] == len(short)
    assert checked.flagged_unknown_demos == ["zzz"]
    assert checked.n_input == 21 == checked.n_kept + checked.n_dropped
    assert set(kept.demo_ids).isdisjoint(reasons)
    assert len(kept) + len(reasons) == 21


def test_split_counts_scale_with_the_kept_demos() -> None:
    w = SplitWeights()
    assert split_counts(40, w) == {"val": 5, "test": 5, "train": 30}
    assert split_counts(37, w) == {"val": 5, "test": 5, "train": 27}
    assert split_counts(10, w) == {"val": 1, "test": 1, "train": 8}
    assert split_counts(3, w) == {"val": 1, "test": 1, "train": 1}
    assert split_counts(2, w) == {"val": 0, "test": 0, "train": 2}
    with pytest.raises(ValueError, match="no training demo"):
        split_counts(2, SplitWeights(train=1, val=50, test=50))


def test_splits_are_stratified_seeded_and_honoured(rng: np.random.Generator) -> None:
    demos, _ = make_demos(rng, {"a": 40, "b": 10})
    params = FilterParams(min_sigma_mm=1000.0)  # no outliers: count the splits exactly
    kept, report = filter_demos(demos, {}, params, np.random.default_rng(5))
    assert report["tasks"]["a"]["splits"] == {"train": 30, "val": 5, "test": 5}
    assert report["tasks"]["b"]["splits"] == {"train": 8, "val": 1, "test": 1}
    again, _ = filter_demos(demos, {}, params, np.random.default_rng(5))
    pd.testing.assert_frame_equal(kept.index, again.index)
    other, _ = filter_demos(demos, {}, params, np.random.default_rng(6))
    assert not other.index["split"].equals(kept.index["split"])

    # an index that already carries splits is kept as it is
    preset = replace(kept, index=kept.index.assign(split="test"))
    honoured, report = filter_demos(preset, {}, params, np.random.default_rng(5))
    assert report["splits_honoured"] and set(honoured.index["split"]) == {"test"}

    mixed = kept.index.copy()
    mixed.loc[3, "split"] = "unassigned"
    with pytest.raises(ValueError, match=r"row 3 .* 'unassigned' while other rows"):
        filter_demos(replace(kept, index=mixed), {}, params, np.random.default_rng(5))


def test_flagged_report_forms() -> None:
    assert flagged_from_report(None) == {}
    assert flagged_from_report({"other": 1}) == {}
    assert flagged_from_report({"flagged": ["d1"]}) == {"d1": "flagged by perception"}
    assert flagged_from_report({"flagged": {"d1": "gap"}}) == {"d1": "gap"}
    with pytest.raises(ValueError, match=r"flagged\[0\]"):
        flagged_from_report({"flagged": [3]})
