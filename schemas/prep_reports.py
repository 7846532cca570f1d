"""JSON artifacts of the preprocessing stages: reports/filter.json, reports/align.json,
data/normalised/stats.json. Stages validate a report with its model before writing it."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from schemas.contract import JsonRecord

FilterReason = Literal["too_short", "flagged_upstream", "outlier"]


class FilterDrop(JsonRecord):
    demo_id: str
    task: str
    reason: FilterReason
    detail: str
    n_steps: int = Field(ge=0)
    # outliers only: the pass that removed the demo and its z-scores in that pass
    # (per axis x, y, z, or one Euclidean value)
    pass_: int | None = Field(default=None, ge=1, alias="pass")
    z_start: list[float] | None = None
    z_end: list[float] | None = None
    max_abs_z: float | None = None


class SplitCounts(JsonRecord):
    train: int = Field(ge=0)
    val: int = Field(ge=0)
    test: int = Field(ge=0)


class FilterTask(JsonRecord):
    n_input: int = Field(ge=0)
    n_kept: int = Field(ge=0)
    n_passes: int = Field(ge=0)
    dropped: dict[FilterReason, int]
    splits: SplitCounts


class FilterReport(JsonRecord):
    n_input: int = Field(ge=0)
    n_kept: int = Field(ge=0)
    n_dropped: int = Field(ge=0)
    dropped_by_reason: dict[FilterReason, int]
    splits: SplitCounts
    splits_honoured: bool
    criterion: Literal["per_axis", "euclidean"]
    n_sigma: float
    tasks: dict[str, FilterTask]
    dropped: list[FilterDrop]
    flagged_unknown_demos: list[str]

    @model_validator(mode="after")
    def _counts_add_up(self) -> FilterReport:
        if self.n_input != self.n_kept + self.n_dropped or self.n_dropped != len(self.dropped):
            raise ValueError(
                f"filter report: n_input {self.n_input} != n_kept {self.n_kept} + "
                f"n_dropped {self.n_dropped} (listed: {len(self.dropped)})"
            )
        if sum(self.dropped_by_reason.values()) != self.n_dropped:
            raise ValueError("filter report: dropped_by_reason does not add up to n_dropped")
        if self.splits.train + self.splits.val + self.splits.test != self.n_kept:
            raise ValueError("filter report: split counts do not add up to n_kept")
        for name, t in self.tasks.items():
            if t.n_input != t.n_kept + sum(t.dropped.values()):
                raise ValueError(f"filter report: task {name!r} counts do not add up")
        return self


class AlignTask(JsonRecord):
    reference: str
    n_steps: int = Field(ge=1)
    n_input: int = Field(ge=0)
    n_aligned: int = Field(ge=0)
    n_dropped: int = Field(ge=0)


class AlignDemo(JsonRecord):
    demo_id: str
    task: str
    split: str
    n_steps_in: int = Field(ge=1)
    ratio: float = Field(ge=1)
    resampled: bool
    cost_mean: float = Field(ge=0)
    max_dev_steps: float = Field(ge=0)
    mean_dev_steps: float = Field(ge=0)
    frac_straight_moves: float = Field(ge=0, le=1)


class AlignDrop(JsonRecord):
    demo_id: str
    task: str
    n_steps: int
    reference: str
    reference_n_steps: int
    ratio: float
    reason: str


class AlignReport(JsonRecord):
    n_input: int = Field(ge=0)
    n_aligned: int = Field(ge=0)
    n_dropped: int = Field(ge=0)
    method: Literal["dtw", "none"]
    on_ratio: Literal["drop", "resample"]
    reference_from: Literal["train", "all"]
    step_pattern: str
    cost: str
    tasks: dict[str, AlignTask]
    demos: list[AlignDemo]
    dropped: list[AlignDrop]

    @model_validator(mode="after")
    def _counts_add_up(self) -> AlignReport:
        if (
            self.n_input != self.n_aligned + self.n_dropped
            or self.n_aligned != len(self.demos)
            or self.n_dropped != len(self.dropped)
        ):
            raise ValueError(
                f"align report: n_input {self.n_input} != n_aligned "
                f"{self.n_aligned} + n_dropped {self.n_dropped}"
            )
        return self


class StatsFile(JsonRecord):
    """data/normalised/stats.json (tptraj.prep.normalise.NormStats.to_json)."""

    mean: list[float] = Field(min_length=3, max_length=3)
    scale: float = Field(gt=0)
    units: Literal["mm"]
    rule: str
