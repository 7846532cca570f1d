"""The four stage scripts end to end in a scratch project directory (params.yaml + data/)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from schemas.prep_reports import AlignReport, FilterReport, StatsFile
from stages import align, augment, normalise
from stages import filter as filter_stage
from tptraj import io
from tptraj.data import DemoSet
from tptraj.prep.normalise import NormStats

from .test_prep_synth import make_demos

ROOT = Path(__file__).resolve().parents[1]


def test_stages_filter_to_augment(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    shutil.copy(ROOT / "params.yaml", tmp_path / "params.yaml")
    demos, _ = make_demos(np.random.default_rng(2), {"a": 12, "b": 9}, position_only=("b",))
    demos.write(tmp_path / "data" / "demos")
    io.write_json(
        {"flagged": [{"demo_id": "a_001", "reason": "tracker_gap", "detail": "x"}]},
        tmp_path / "reports" / "perception.json",
    )
    monkeypatch.chdir(tmp_path)
    for stage in (filter_stage, align, normalise, augment):
        stage.main()
    f_report = FilterReport.model_validate(io.read_json("reports/filter.json"))
    assert f_report.n_input == 21 and f_report.dropped_by_reason["flagged_upstream"] == 1
    a_report = AlignReport.model_validate(io.read_json("reports/align.json"))
    assert a_report.n_input == f_report.n_kept
    stats = NormStats.from_json(
        StatsFile.model_validate(io.read_json("data/normalised/stats.json")).model_dump()
    )
    normalised = DemoSet.read("data/normalised", stats=stats)
    augmented = DemoSet.read("data/augmented", stats=stats)
    copies = io.read_params_file("params.yaml")["augment"]["copies"]
    n_train = int((normalised.index["split"] == "train").sum())
    assert len(augmented) == n_train * (1 + copies)
    back = normalised.to_world()
    aligned = DemoSet.read("data/aligned")
    assert back.trajectories is not None and aligned.trajectories is not None
    np.testing.assert_allclose(
        back.trajectories[["x", "y", "z"]], aligned.trajectories[["x", "y", "z"]], atol=1e-9
    )

    # without a perception report nothing is flagged
    Path("reports/perception.json").unlink()
    filter_stage.main()
    assert (
        FilterReport.model_validate(io.read_json("reports/filter.json")).dropped_by_reason[
            "flagged_upstream"
        ]
        == 0
    )
