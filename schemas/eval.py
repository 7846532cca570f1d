"""Artifacts of `evaluate`: every model's predicted trajectory for every test demo (world mm),
the scores (`eval/metrics.json`, tptraj.metrics) and `eval/ade.csv`."""

from __future__ import annotations

from typing import ClassVar

from pydantic import Field

from schemas.contract import ArtifactRow, JsonRecord
from schemas.demos import TrajectoryRow


class PredictionRow(TrajectoryRow):
    """One predicted gripper pose: the TrajectoryRow columns, then the `model` that made it."""

    primary_key: ClassVar[tuple[str, ...]] = ("model", "demo_id", "step")
    # steps are contiguous per (model, demo); demo ids repeat across models
    contiguous: ClassVar[tuple[str, str] | None] = None
    # a model's output, not a trajectory of record: its signs are whatever the model emits
    sign_continuous: ClassVar[bool] = False

    model: str = Field(min_length=1)


class AdeRow(ArtifactRow):
    """`eval/ade.csv` row for `dvc plots` (task "all" = every test demo)."""

    primary_key: ClassVar[tuple[str, ...]] = ("model", "task")

    label: str = Field(min_length=1)  # "model | task": the bar's name in `dvc plots`
    model: str = Field(min_length=1)
    task: str = Field(min_length=1)
    ade_mm: float = Field(ge=0)
    ade_mm_std: float = Field(ge=0)


class ScoreSummary(JsonRecord):
    """Scores over a set of test demos: means (and the ADE's std, ddof 0) over the demos."""

    n_demos: int = Field(ge=1)
    ade_mm: float = Field(ge=0)
    ade_mm_std: float = Field(ge=0)
    start_mm: float = Field(ge=0)
    end_mm: float = Field(ge=0)
    ndq: float | None = Field(ge=0)  # None: no demo with a known gripper orientation


class TaskScores(ScoreSummary):
    fit_s: float | None = Field(ge=0)  # None: the model's run record has no time for it


class ModelScores(JsonRecord):
    all: ScoreSummary
    tasks: dict[str, TaskScores]
    fit_s: float | None = Field(ge=0)
    infer_ms_per_traj: float = Field(ge=0)


class MetricsFile(JsonRecord):
    """`eval/metrics.json`: per model of params `models`, over all test demos and per task."""

    models: dict[str, ModelScores]
