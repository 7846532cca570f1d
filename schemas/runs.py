"""`models/checkpoints/<name>/run.json`: what `train@<name>` did, read by `evaluate` (fit times)."""

from __future__ import annotations

from typing import ClassVar

from pydantic import Field

from schemas.contract import JsonRecord


class RunRecord(JsonRecord):
    model: str = Field(min_length=1)
    # seconds of training, those of the runs a resumed fit continued included
    fit_s: float = Field(ge=0)
    resumed_s: float = Field(ge=0)
    task_fit_s: dict[str, float]
    seed: int
    train_source: str
    n_train: int = Field(ge=1)
    n_val: int = Field(ge=0)


class ResidualScore(JsonRecord):
    position_residual: float = Field(ge=0, le=1)
    val_ade_mm: float = Field(ge=0)


class HullChoiceRecord(JsonRecord):
    """`<model dir>/hull_choice.json` of an ensemble with `choose_position_residual`: the
    residual its members predict with, and every candidate's validation ADE (the protocol's)."""

    FILE: ClassVar[str] = "hull_choice.json"
    position_residual: float = Field(ge=0, le=1)
    candidates: list[ResidualScore] = Field(min_length=1)
