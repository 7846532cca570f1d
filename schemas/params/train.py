"""Section `train`: what every `train@<model>` stage shares (the model's own
hyperparameters live in `models.<name>`)."""

from __future__ import annotations

from pydantic import Field

from schemas.params.base import ParamsSection


class TrainParams(ParamsSection):
    # the only source of randomness of a fit (weights, dropout, batch order)
    seed: int = Field(default=0, ge=0)
    # torch intra-op threads; results are deterministic for a fixed value on CPU
    threads: int = Field(default=2, ge=1)
    # draw a progress bar on stderr (epoch, loss, val ADE, time left)
    progress: bool = True
