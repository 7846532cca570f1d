"""Artifacts of `evaluate`: every model's predicted trajectory for every test demo (world mm)."""

from __future__ import annotations

from typing import ClassVar

from pydantic import Field

from schemas.contract import ArtifactRow
from schemas.demos import TrajectoryRow


class PredictionRow(TrajectoryRow):
    """One predicted gripper pose: the TrajectoryRow columns, then the `model` that made it."""

    primary_key: ClassVar[tuple[str, ...]] = ("model", "demo_id", "step")
    # steps are contiguous per (model, demo); demo ids repeat across models
    contiguous: ClassVar[tuple[str, str] | None] = None

    model: str = Field(min_length=1)


class AdeRow(ArtifactRow):
    """`eval/ade.csv` row for `dvc plots` (task "all" = every test demo)."""

    primary_key: ClassVar[tuple[str, ...]] = ("model", "task")

    label: str = Field(min_length=1)  # "model | task": the bar's name in `dvc plots`
    model: str = Field(min_length=1)
    task: str = Field(min_length=1)
    ade_mm: float = Field(ge=0)
    ade_mm_std: float = Field(ge=0)
