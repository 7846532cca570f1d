"""The estimator protocol every method implements, and the registry `evaluate` loops over.

Contract (scikit-learn style, design.md §5):
- `__init__(config)` stores hyperparameters only (a pydantic config); learned state lives in
  attributes ending in `_`; using an unfitted model raises `NotFittedError`.
- `fit(train, val, rng) -> self`: `train`/`val` are DemoSets, normally normalised
  (`DemoSet.stats` set); the model keeps those stats.
- `predict(scenes) -> trajectories`: a TrajectoryRow table with `index.n_steps` steps per
  scene, in the units of its input (world scenes in, world mm out; normalised in, normalised
  out). Normalisation happens here, outside the network, like LeRobot's pre/post processors.
- `save(dir)` / `load(dir)`: JSON + safetensors/npz, never pickle.
"""

from __future__ import annotations

import importlib
import json
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Self

import numpy as np
import pandas as pd
from pydantic import BaseModel

from schemas.runs import RunRecord
from tptraj import io
from tptraj.data import DemoSet, read_stats
from tptraj.geometry import quat_normalise
from tptraj.prep.normalise import NormStats


class NotFittedError(RuntimeError):
    """predict/save called before fit (or load)."""


@dataclass(frozen=True)
class FitContext:
    """Optional services of a training run; models that train in one shot ignore them.

    run_dir: where an iterative model keeps checkpoints; rerunning `fit` with the same
        run_dir, config, data and seed resumes from the last checkpoint.
    live: a `dvclive.Live` for per-epoch metrics (the caller owns it and ends it).
    progress: draw a progress bar on stderr.
    on_epoch_end: called with the finished epoch number (1-based) after its checkpoint.
    """

    run_dir: Path | None = None
    live: Any | None = None
    progress: bool = False
    on_epoch_end: Callable[[int], None] | None = None


class TrajectoryModel(ABC):
    """Base class: owns units handling, config persistence and the fitted check."""

    name: ClassVar[str]
    config_class: ClassVar[type[BaseModel]]
    # train@<name> fits on data/augmented instead of the normalised train split
    trains_on_augmented: ClassVar[bool] = False

    def __init__(self, config: BaseModel | None = None) -> None:
        self.config = config if config is not None else self.config_class()
        if not isinstance(self.config, self.config_class):
            raise TypeError(
                f"{type(self).__name__}: config must be {self.config_class.__name__}, "
                f"got {type(self.config).__name__}"
            )
        self.stats_: NormStats | None = None
        self.fitted_ = False
        self.fit_context: FitContext = FitContext()
        # training seconds spent by the earlier, interrupted runs that the last fit resumed
        # from (its checkpoint's clock); 0 for a fresh fit and for one-shot models
        self.resumed_s_ = 0.0
        # per-task fit seconds of the last fit (one-shot models; empty after load): a run's
        # record, kept out of the saved model so that the same params save the same bytes
        self.fit_seconds_: dict[str, float] = {}

    # --- public protocol -----------------------------------------------------------------

    def fit(
        self,
        train: DemoSet,
        val: DemoSet | None,
        rng: np.random.Generator,
        context: FitContext | None = None,
    ) -> Self:
        if train.trajectories is None or len(train) == 0:
            raise ValueError(f"{self.name}.fit: the training set has no demonstrations")
        if train.stats is None:
            raise ValueError(
                f"{self.name}.fit: expected a normalised training set "
                "(DemoSet.stats set); got world units"
            )
        self.stats_ = train.stats
        val_n = None if val is None else val.to_normalised(train.stats)
        self.fit_context = context if context is not None else FitContext()
        try:
            self._fit(train, val_n, rng)
        finally:  # the context (a live logger, a callback) belongs to this call only
            self.fit_context = FitContext()
        self.fitted_ = True
        return self

    def predict(self, scenes: DemoSet) -> pd.DataFrame:
        self._check_fitted()
        assert self.stats_ is not None
        request = scenes.to_normalised(self.stats_).without_trajectories()
        out = self._predict(request)
        q = quat_normalise(out[["qx", "qy", "qz", "qw"]].to_numpy(np.float64))
        out[["qx", "qy", "qz", "qw"]] = q
        return (
            out
            if scenes.stats is not None and scenes.stats == self.stats_
            else self._to_units(out, scenes.stats)
        )

    def save(self, directory: str | Path) -> None:
        self._check_fitted()
        assert self.stats_ is not None
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        io.write_json(
            {"model": self.name, "config": self.config.model_dump(mode="json")}, d / "config.json"
        )
        io.write_json(self.stats_.to_json(), d / "stats.json")
        self._save_state(d)

    @classmethod
    def load(cls, directory: str | Path) -> Self:
        d = Path(directory)
        meta = io.read_json(d / "config.json")
        if meta.get("model") != cls.name:
            raise ValueError(
                f"{d / 'config.json'}: model is {meta.get('model')!r}, expected {cls.name!r}"
            )
        model = cls(cls.config_class.model_validate(meta["config"]))
        model.stats_ = read_stats(d / "stats.json")
        model._load_state(d)
        model.fitted_ = True
        return model

    # --- for subclasses ------------------------------------------------------------------

    @abstractmethod
    def _fit(self, train: DemoSet, val: DemoSet | None, rng: np.random.Generator) -> None:
        """Learn from normalised demos."""

    @abstractmethod
    def _predict(self, request: DemoSet) -> pd.DataFrame:
        """Normalised TrajectoryRow table for a normalised request (no trajectories)."""

    @abstractmethod
    def _save_state(self, directory: Path) -> None: ...

    @abstractmethod
    def _load_state(self, directory: Path) -> None: ...

    # --- helpers -------------------------------------------------------------------------

    def _check_fitted(self) -> None:
        if not self.fitted_:
            raise NotFittedError(f"{self.name}: call fit() (or load()) before predict()/save()")

    def _to_units(self, normalised: pd.DataFrame, target: NormStats | None) -> pd.DataFrame:
        assert self.stats_ is not None
        world = self.stats_.inverse(normalised)
        return world if target is None else target.forward(world)


REGISTRY: dict[str, type[TrajectoryModel]] = {}


def register(cls: type[TrajectoryModel]) -> type[TrajectoryModel]:
    """Class decorator: make a model available to train@<name> and evaluate."""
    if cls.name in REGISTRY and REGISTRY[cls.name] is not cls:
        raise ValueError(f"register: model name {cls.name!r} is taken by {REGISTRY[cls.name]}")
    REGISTRY[cls.name] = cls
    return cls


def get_model_class(name: str) -> type[TrajectoryModel]:
    """The registered class `name`, importing the module that defines it if need be."""
    from tptraj.models import registry

    if name not in REGISTRY:
        if name in registry.MODULES:
            importlib.import_module(registry.MODULES[name])
        else:
            registry.import_all()
    if name not in REGISTRY:
        known = sorted(set(REGISTRY) | set(registry.MODULES))
        raise KeyError(f"model {name!r} is not registered; known: {known}")
    return REGISTRY[name]


def model_config(
    name: str, path: io.PathLike = "params.yaml"
) -> tuple[type[TrajectoryModel], BaseModel]:
    """The class and the validated config of entry `name` of params `models`: the registered
    model `name`, or the one its `class` key names (the rest of the entry is its config)."""
    from tptraj.models.registry import CLASS_KEY, class_of

    entry = io.read_params_entry(f"models.{name}", path)
    named = isinstance(entry, dict) and CLASS_KEY in entry
    try:
        cls = get_model_class(class_of(name, entry, str(path)))
    except KeyError as err:
        hint = "" if named else f"; or give the entry '{CLASS_KEY}: <one of those>'"
        raise KeyError(f"{path}: params 'models.{name}': {err.args[0]}{hint}") from err
    config = {k: v for k, v in entry.items() if k != CLASS_KEY} if named else entry
    return cls, io.validate_params(config, cls.config_class, f"models.{name}", path)


def trained_beside(directory: str | Path) -> str:
    """What a path that holds no saved model should have been, for its error: the models
    inside it (`models/` given for `models/<key>`), else those beside it (a mistyped key)."""
    d = Path(directory)
    for where, folder in (("inside it", d), ("beside it", d.parent)):
        found = sorted(str(c.parent) for c in folder.glob("*/config.json"))
        if found:
            return f"no config.json; the trained models {where}: {', '.join(found)}"
    return "no config.json, and no trained model beside it: run `dvc repro` first"


def load_model(directory: str | Path) -> TrajectoryModel:
    """A fitted model saved by `save`, of the registered class its config.json names."""
    path = Path(directory) / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"{directory}: not a trained model ({trained_beside(directory)})")
    name = io.read_json(path).get("model")
    if not isinstance(name, str):
        raise ValueError(f"{path}: expected the key 'model' (a registered model), got {name!r}")
    return get_model_class(name).load(directory)


def load_fitted(
    models_dir: Path, names: list[str]
) -> tuple[dict[str, TrajectoryModel], dict[str, dict[str, Any]]]:
    """The fitted models `<models_dir>/<name>/` (`names`: entries of params `models`, each
    loaded as the class it was saved as) and their fit times from train@<name>'s
    `<models_dir>/checkpoints/<name>/run.json` ({"total": s, "tasks": {task: s}}; None and {}
    for a model saved by other means than the train stage)."""
    models, times = {}, {}
    for name in names:
        directory = models_dir / name
        if not (directory / "config.json").exists():
            raise FileNotFoundError(
                f"{directory}/config.json: model {name!r} of params 'models' has not been "
                f"trained (run train@{name})"
            )
        models[name] = load_model(directory)
        run = models_dir / "checkpoints" / name / "run.json"
        record = io.read_record(run, RunRecord) if run.exists() else None
        times[name] = {
            "total": record.fit_s if record else None,
            "tasks": dict(record.task_fit_s) if record else {},
        }
    return models, times


def check_scene_axis(name: str, config: BaseModel, up_axis: str) -> None:
    """A model whose config names a vertical axis (the frame-based ones build their paired
    frames about it) must use the scene's: the two are separate params entries."""
    declared = getattr(config, "up_axis", None)
    if declared is not None and declared != up_axis:
        raise ValueError(
            f"params.yaml: models.{name}.up_axis is {declared!r} but scene.up_axis is "
            f"{up_axis!r} (expected the same vertical for the scene and the model)"
        )


def save_arrays(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Numeric state as .npz without pickle (object arrays refused)."""
    for key, value in arrays.items():
        if np.asarray(value).dtype == object:
            raise TypeError(f"save_arrays: {key} is an object array (would need pickle)")
    with io.atomic_path(path, ".npz") as tmp, open(tmp, "wb") as handle:
        np.savez(handle, **arrays)  # type: ignore[arg-type]


def load_arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def dump_json(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True)
