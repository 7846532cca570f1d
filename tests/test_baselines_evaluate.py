"""The evaluate stage end to end on a tiny lab (fitted baselines in a temporary workspace)."""

from __future__ import annotations

import numpy as np
import pytest

from schemas.eval import PredictionRow
from schemas.runs import RunRecord
from tests.conftest import make_tiny_lab, normalised_splits
from tptraj import io
from tptraj.models.protocol import get_model_class

MODELS = ["mean", "ridge", "tpgmm"]


def test_evaluate_stage_writes_the_scoreboard(tmp_path, monkeypatch, capsys) -> None:
    world = make_tiny_lab(seed=2, n_demos=10)
    train, val, _ = normalised_splits(world)
    world.write(tmp_path / "data/aligned")
    world.to_normalised(train.stats).write(tmp_path / "data/normalised")
    io.write_json(train.stats.to_json(), tmp_path / "data/normalised/stats.json")
    for name in MODELS:
        get_model_class(name)().fit(train, val, np.random.default_rng(0)).save(
            tmp_path / "models" / name
        )
    # fit times come from each run's record (train@<name> writes it), not from the model
    for name, fit_s, tasks in [("mean", 0.25, {}), ("tpgmm", 0.5, {"reach": 0.125, "push": 0.375})]:
        record = RunRecord(
            model=name,
            fit_s=fit_s,
            resumed_s=0.0,
            task_fit_s=tasks,
            seed=0,
            train_source="data/normalised",
            n_train=len(train),
            n_val=len(val),
        )
        io.write_record(record, tmp_path / "models/checkpoints" / name / "run.json")
    (tmp_path / "params.yaml").write_text(
        "paths: {}\nevaluate: {n_plot_demos: 2}\nmodels:\n"
        + "".join(f"  {m}: {{}}\n" for m in MODELS)
    )
    monkeypatch.chdir(tmp_path)
    from stages.evaluate import main

    main()
    metrics = io.read_json(tmp_path / "eval/metrics.json")["models"]
    assert list(metrics) == MODELS
    assert metrics["mean"]["fit_s"] == 0.25 and metrics["ridge"]["fit_s"] is None
    assert metrics["tpgmm"]["tasks"]["push"]["ndq"] is None  # position-only task
    assert metrics["tpgmm"]["tasks"]["reach"]["ndq"] >= 0
    assert metrics["ridge"]["all"]["ade_mm"] < metrics["mean"]["all"]["ade_mm"]
    assert metrics["tpgmm"]["tasks"]["reach"]["fit_s"] == 0.125
    assert metrics["tpgmm"]["fit_s"] == 0.5 and metrics["mean"]["tasks"]["reach"]["fit_s"] is None
    pred = io.read_table(tmp_path / "eval/predictions.parquet", PredictionRow)
    n_test = len(world.split("test"))
    assert pred.groupby("model")["demo_id"].nunique().to_dict() == {m: n_test for m in MODELS}
    names = {p.name for p in (tmp_path / "eval/plots").iterdir()}
    assert names == {
        "ade.png",
        "predictions_push.png",
        "predictions_reach.png",
        "correlation_push.png",
        "correlation_reach.png",
    }
    assert (tmp_path / "eval/ade.csv").read_text().startswith("label,model,task,ade_mm,ade_mm_std")
    out = capsys.readouterr().out
    assert "ADE mm" in out and "n/a" in out
    # a run record that is not train@<name>'s is named, not read as "no fit time"
    io.write_json({"fit_s": 0.25}, tmp_path / "models/checkpoints/mean/run.json")
    with pytest.raises(ValueError, match=r"checkpoints/mean/run\.json: 'model': Field required"):
        main()


def test_evaluate_names_an_untrained_model(tmp_path, monkeypatch) -> None:
    (tmp_path / "params.yaml").write_text("paths: {}\nevaluate: {}\nmodels: {ridge: {}}\n")
    monkeypatch.chdir(tmp_path)
    from stages.evaluate import main

    with pytest.raises(FileNotFoundError, match="train@ridge"):
        main()
