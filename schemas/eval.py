"""Artifacts of `evaluate`: every model's predicted trajectory for every test demo (world mm)."""

from __future__ import annotations

from typing import ClassVar

from pydantic import Field

from schemas.contract import QUAT_COLUMNS, ArtifactRow


class PredictionRow(ArtifactRow):
    """One predicted gripper pose: model, test demo, step (TrajectoryRow layout + `model`)."""

    primary_key: ClassVar[tuple[str, ...]] = ("model", "demo_id", "step")
    quaternions: ClassVar[tuple[tuple[str, str, str, str], ...]] = (QUAT_COLUMNS,)

    model: str = Field(min_length=1)
    demo_id: str = Field(min_length=1)
    step: int = Field(ge=0)
    t: float = Field(ge=0)
    x: float
    y: float
    z: float
    qx: float = Field(ge=-1, le=1)
    qy: float = Field(ge=-1, le=1)
    qz: float = Field(ge=-1, le=1)
    qw: float = Field(ge=-1, le=1)


class AdeRow(ArtifactRow):
    """`eval/ade.csv` row for `dvc plots` (task "all" = every test demo)."""

    primary_key: ClassVar[tuple[str, ...]] = ("model", "task")

    label: str = Field(min_length=1)  # "model | task": the bar's name in `dvc plots`
    model: str = Field(min_length=1)
    task: str = Field(min_length=1)
    ade_mm: float = Field(ge=0)
    ade_mm_std: float = Field(ge=0)
