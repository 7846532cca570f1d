"""One contract test over every registered model (design.md §5)."""

from __future__ import annotations

import importlib
import pkgutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

import tptraj.models
from schemas.contract import validate_frame
from schemas.demos import TrajectoryRow
from tests.conftest import make_tiny_lab, normalised_splits
from tests.test_transformer import TINY as TINY_NETWORK
from tptraj.models import registry
from tptraj.models.protocol import REGISTRY, NotFittedError, TrajectoryModel, get_model_class

registry.import_all()  # fills REGISTRY

# small configs so the iterative models fit in a second; every other field keeps its default
TINY_TRANSFORMER: dict[str, object] = {**TINY_NETWORK, "max_epochs": 3}
TINY: dict[str, dict[str, object]] = {
    "tp_transformer": TINY_TRANSFORMER,
    "tp_transformer_ensemble": {"members": 2, "model": TINY_TRANSFORMER},
}


def make(name: str) -> TrajectoryModel:
    cls = REGISTRY[name]
    return cls(cls.config_class.model_validate(TINY.get(name, {})))


@pytest.fixture(scope="module")
def splits():
    torch.set_num_threads(1)
    return normalised_splits(make_tiny_lab(seed=3, n_demos=10))


@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_contract(name: str, splits, tmp_path) -> None:
    train, val, test = splits
    with pytest.raises(NotFittedError):
        make(name).predict(test)

    model = make(name).fit(train, val, np.random.default_rng(5))
    assert model.fit(train, val, np.random.default_rng(5)) is model  # fit returns self
    pred = model.predict(test)
    validate_frame(pred, TrajectoryRow, f"{name} prediction")
    assert list(pd.unique(pred["demo_id"])) == test.demo_ids
    sizes = pred.groupby("demo_id", sort=False).size()
    assert (sizes.to_numpy() == test.index["n_steps"].to_numpy()).all()
    q = pred[["qx", "qy", "qz", "qw"]].to_numpy()
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)
    assert np.isfinite(pred[["x", "y", "z"]].to_numpy()).all()

    # world scenes in -> world mm out, consistent with the normalised prediction
    world = model.predict(test.to_world())
    np.testing.assert_allclose(
        world[["x", "y", "z"]].to_numpy(),
        test.stats.inverse(pred)[["x", "y", "z"]].to_numpy(),
        atol=1e-6,
    )

    again = make(name).fit(train, val, np.random.default_rng(5)).predict(test)
    pd.testing.assert_frame_equal(pred, again)

    model.save(tmp_path / name)
    loaded = REGISTRY[name].load(tmp_path / name)
    pd.testing.assert_frame_equal(loaded.predict(test), pred, atol=1e-9, rtol=0)
    assert not list(tmp_path.rglob("*.pkl")) and not list(tmp_path.rglob("*.pickle"))


def test_registry_names_the_module_of_every_model() -> None:
    # every module of the package, not only those the registry names: a model whose module
    # is missing from MODULES would otherwise go unseen
    for info in pkgutil.walk_packages(tptraj.models.__path__, "tptraj.models."):
        importlib.import_module(info.name)
    ours = {name: cls for name, cls in REGISTRY.items() if cls.__module__.startswith("tptraj.")}
    assert {name: cls.__module__ for name, cls in ours.items()} == registry.MODULES
    assert get_model_class("ridge") is REGISTRY["ridge"]
    with pytest.raises(KeyError, match=r"'tp_transformr' is not registered; known: \[.*'tpgmm'"):
        get_model_class("tp_transformr")


def test_a_baseline_stage_does_not_import_torch() -> None:
    # a fresh interpreter: this one has imported torch already
    code = (
        "import sys\n"
        "import stages.train\n"
        "from tptraj.models.protocol import get_model_class\n"
        "get_model_class('ridge_select'); get_model_class('tpgmm')\n"
        "assert 'torch' not in sys.modules, 'torch imported'\n"
        "get_model_class('tp_transformer_ensemble')\n"
        "assert 'torch' in sys.modules\n"
    )
    root = Path(__file__).resolve().parents[1]
    subprocess.run([sys.executable, "-c", code], cwd=root, check=True, timeout=120)
