"""Section `evaluate`: what is scored and plotted (the models are those of section `models`)."""

from __future__ import annotations

from pydantic import Field

from schemas.params.base import ParamsSection


class EvaluateParams(ParamsSection):
    # test demos per task drawn (seeded) for the prediction-vs-truth figures
    n_plot_demos: int = Field(default=3, ge=1, le=20)
    seed: int = Field(default=0, ge=0)
    dpi: int = Field(default=90, ge=30, le=600)
