"""stages/train.py end to end in a temporary project: generic over the registry, seeded,
resumable, with DVCLive curves for the transformer and a fit time for one-shot models."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
import yaml
from pydantic import BaseModel, ConfigDict

from stages.train import main
from tests.test_transformer import TINY, synthetic_demos
from tptraj import io
from tptraj.data import POSE, DemoSet
from tptraj.models.protocol import (
    REGISTRY,
    TrajectoryModel,
    get_model_class,
    load_fitted,
    load_model,
)
from tptraj.models.transformer import TPTransformer
from tptraj.prep.normalise import fit_stats

torch.set_num_threads(1)


def make_project(root: Path, models: dict[str, object]) -> DemoSet:
    rng = np.random.default_rng(11)
    train = synthetic_demos(3, rng, "train", prefix="t")
    val = synthetic_demos(2, rng, "val", prefix="v")
    assert train.trajectories is not None and val.trajectories is not None
    stats = fit_stats(train.trajectories)
    both = DemoSet(
        pd.concat([train.index, val.index], ignore_index=True),
        pd.concat([train.scenes, val.scenes], ignore_index=True),
        pd.concat([train.trajectories, val.trajectories], ignore_index=True),
    )
    both.to_normalised(stats).write(root / "data/normalised")
    io.write_json(stats.to_json(), root / "data/normalised/stats.json")
    train.to_normalised(stats).write(root / "data/augmented")
    (root / "params.yaml").write_text(
        yaml.safe_dump(
            {
                "paths": {},
                "scene": {},
                "train": {"seed": 3, "threads": 1, "progress": False},
                "models": models,
            }
        )
    )
    return val


def test_train_stage_fits_saves_logs_and_resumes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    val = make_project(
        tmp_path, {"tp_transformer": {**TINY, "max_epochs": 4, "checkpoint_every": 2}}
    )
    monkeypatch.chdir(tmp_path)
    main(["tp_transformer"])
    model = TPTransformer.load("models/tp_transformer")
    pred = model.predict(val.without_trajectories())
    assert len(pred) == int(val.index["n_steps"].sum())
    curve = pd.read_csv("dvclive/tp_transformer/plots/metrics/val_ade_mm.tsv", sep="\t")
    assert list(curve["step"]) == [0, 1, 2, 3]
    assert curve["val_ade_mm"].to_numpy() == pytest.approx(
        [h["val_ade_mm"] for h in model.history_]
    )
    for metric in ("train_loss", "val_ndq", "lr"):
        assert Path(f"dvclive/tp_transformer/plots/metrics/{metric}.tsv").exists()
    summary = io.read_json("dvclive/tp_transformer/metrics.json")
    assert summary["fit_s"] > 0
    first = io.read_json("models/checkpoints/tp_transformer/run.json")
    assert first["resumed_s"] == 0.0
    assert Path("models/checkpoints/tp_transformer/last.safetensors").exists()

    # a rerun finds the finished checkpoint: same model, same curves, no epoch retrained
    main(["tp_transformer"])
    again = TPTransformer.load("models/tp_transformer")
    for k, v in model.net_.state_dict().items():
        assert torch.equal(v, again.net_.state_dict()[k])
    assert again.history_ == model.history_
    rerun_curve = pd.read_csv("dvclive/tp_transformer/plots/metrics/val_ade_mm.tsv", sep="\t")
    assert rerun_curve.equals(curve)
    # ... and reports the training time of the run it resumed, not the seconds of the reload
    rerun = io.read_json("models/checkpoints/tp_transformer/run.json")
    assert 0 < rerun["resumed_s"] <= first["fit_s"]
    assert rerun["fit_s"] >= rerun["resumed_s"]


def test_train_stage_is_generic_and_validates_params(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    class ConstantConfig(BaseModel):
        model_config = ConfigDict(extra="forbid")
        offset: float = 0.0

    class Constant(TrajectoryModel):
        """A one-shot model that knows nothing of FitContext: the mean training pose."""

        name = "test_constant"
        config_class = ConstantConfig

        def _fit(self, train, val, rng):
            assert train.trajectories is not None
            offset = ConstantConfig.model_validate(self.config.model_dump()).offset
            self.pose_ = train.trajectories[POSE].mean().to_numpy() + offset

        def _predict(self, request):
            rows = request.index.loc[request.index.index.repeat(request.index["n_steps"])]
            out = pd.DataFrame(np.tile(self.pose_, (len(rows), 1)), columns=POSE)
            out.insert(0, "t", 0.0)
            out.insert(0, "step", rows.groupby("demo_id").cumcount().to_numpy())
            out.insert(0, "demo_id", rows["demo_id"].to_numpy())
            return out

        def _save_state(self, directory):
            io.write_json({"pose": list(self.pose_)}, directory / "pose.json")

        def _load_state(self, directory):
            self.pose_ = np.asarray(io.read_json(directory / "pose.json")["pose"])

    get_model_class("tp_transformer")  # import the whole registry before adding to it
    REGISTRY[Constant.name] = Constant
    try:
        make_project(tmp_path, {"test_constant": {"offset": 0.0}, "bad": {}})
        monkeypatch.chdir(tmp_path)
        main(["test_constant"])
        assert Constant.load("models/test_constant").pose_.shape == (7,)
        fit_s = pd.read_csv("dvclive/test_constant/plots/metrics/fit_s.tsv", sep="\t")
        assert len(fit_s) == 1 and fit_s["fit_s"].iloc[0] >= 0  # every model has a plot dir
        assert io.read_json("models/checkpoints/test_constant/run.json")["n_train"] == 6
        (tmp_path / "params.yaml").write_text(
            yaml.safe_dump(
                {
                    "paths": {},
                    "scene": {},
                    "train": {"seed": 0},
                    "models": {"test_constant": {"ofset": 1}},
                }
            )
        )
        with pytest.raises(ValueError, match=r"models\.test_constant\.ofset"):
            main(["test_constant"])
        with pytest.raises(KeyError, match=r"'models\.nonexistent' is missing"):
            main(["nonexistent"])
    finally:
        del REGISTRY[Constant.name]


def test_an_entry_with_a_class_trains_that_model_under_its_own_name(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Two configurations of one model side by side: `ridge_stiff: {class: ridge, ...}` trains
    a RidgeBaseline with that config into models/ridge_stiff, and `load_fitted` gives it back
    as a ridge; unknown or malformed classes name the entry."""
    models = {
        "ridge": {},
        "ridge_stiff": {"class": "ridge", "lambdas": [1000.0]},
        "nonesuch": {"lambdas": [1.0]},
        "bad_class": {"class": "nonesuch"},
        "bad_type": {"class": 3},
        "bad_field": {"class": "ridge", "lamdas": [1.0]},
    }
    val = make_project(tmp_path, models)
    monkeypatch.chdir(tmp_path)
    main(["ridge"])
    main(["ridge_stiff"])
    fitted, _ = load_fitted(Path("models"), ["ridge", "ridge_stiff"])
    assert [m.name for m in fitted.values()] == ["ridge", "ridge"]
    assert fitted["ridge_stiff"].config.lambdas == [1000.0]  # type: ignore[attr-defined]
    assert io.read_json("models/ridge_stiff/config.json")["model"] == "ridge"
    assert io.read_json("models/checkpoints/ridge_stiff/run.json")["model"] == "ridge_stiff"
    assert isinstance(load_model("models/ridge_stiff"), type(fitted["ridge"]))
    test = val.without_trajectories()
    stiff, plain = (fitted[k].predict(test)[POSE].to_numpy() for k in ("ridge_stiff", "ridge"))
    assert not np.allclose(stiff, plain)  # the config reached the fit
    with pytest.raises(KeyError, match=r"models\.nonesuch'.*not registered.*'class: <one"):
        main(["nonesuch"])
    with pytest.raises(KeyError, match=r"models\.bad_class'.*'nonesuch' is not registered"):
        main(["bad_class"])
    with pytest.raises(ValueError, match=r"models\.bad_type\.class: expected a registered"):
        main(["bad_type"])
    with pytest.raises(ValueError, match=r"models\.bad_field\.lamdas"):
        main(["bad_field"])


def test_the_same_params_save_the_same_model_bytes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # fit times live in run.json and DVCLive (a run's record), never in the saved model, so a
    # rerun on another machine reproduces the cached artifact's hash
    models = {"ridge": {}, "tpgmm": {"up_axis": "y"}, "tp_transformer": {**TINY, "max_epochs": 2}}
    saved = []
    for run in ("a", "b"):
        root = tmp_path / run
        make_project(root, models)
        monkeypatch.chdir(root)
        for name in models:
            main([name])
        files = sorted(p for p in (root / "models").rglob("*") if p.is_file())
        saved.append({p.relative_to(root): p.read_bytes() for p in files})
    first, second = saved
    for path, data in first.items():
        if path.parts[1] == "checkpoints":  # the run record: its clock differs
            continue
        assert second[path] == data, path
    assert {p.parts[1] for p in first} == {*models, "checkpoints"}
    run_json = io.read_json(tmp_path / "b/models/checkpoints/ridge/run.json")
    assert set(run_json["task_fit_s"]) == {"pick", "stack"} and run_json["fit_s"] > 0
