"""Sections shared by several stages."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict


class ParamsSection(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class PathsParams(ParamsSection):
    """Every artifact location, declared once; dvc.yaml refers to these as ${paths.*}.

    Paths are relative to the directory that holds params.yaml (DVC runs stages there).
    """

    # the recordings the perception stages read (yours: docs/architecture.md §3); by default
    # the synthetic lab's, which `simulate` writes to `sim_raw` and never to `raw`, so that
    # pointing `raw` at a folder of recordings cannot overwrite them
    raw: str = "data/raw"
    sim_raw: str = "data/raw"
    truth: str = "data/truth"  # the synthetic lab's ground truth (written by `simulate`)
    markers: str = "data/markers.parquet"
    demos: str = "data/demos"
    filtered: str = "data/filtered"
    aligned: str = "data/aligned"
    normalised: str = "data/normalised"
    augmented: str = "data/augmented"
    models: str = "models"
    dvclive: str = "dvclive"
    eval: str = "eval"
    reports: str = "reports"


UpAxis = Literal["x", "y", "z", "-x", "-y", "-z"]


class SceneParams(ParamsSection):
    """Facts about the lab: which world axis points up (the tracker's frame need not be z-up)."""

    up_axis: UpAxis = "y"
