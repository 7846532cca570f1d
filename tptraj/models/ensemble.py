"""A deep ensemble of TP-Transformers (`tp_transformer_ensemble`).

`members` networks, each trained on the same data with its own seed (drawn from the fit's
generator), predict the same scenes; the ensemble's pose at each step is their mean:
positions averaged, quaternions sign-aligned to the first member's, summed and renormalised
(the members' orientations are close, so this is their chordal mean). Averaging cancels the
part of each network's error that comes from its own initialisation and batch order, which on
few demonstrations is a large part.

Members may differ in configuration too (`member_overrides`): a member that does not see some
objects' orientations (`hidden_orientation_types`) errs elsewhere than one that sees them, so
the mean cancels more; the gripper's quaternion then comes from the members that see every
orientation only, since the others predict it worse (benchmarks/assembly/EXPERIMENTS.md ⁴⁷).

Each member checkpoints in `<run_dir>/member_<k>/` (an interrupted ensemble resumes in the
member it was training) and logs to the run's DVCLive as `member_<k>/<metric>`. The saved
model is the ensemble's config and stats plus one ordinary TP-Transformer per member in
`member_<k>/`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from schemas.params.transformer import TransformerEnsembleParams
from tptraj.data import DemoSet
from tptraj.geometry import quat_mean_grouped
from tptraj.models.protocol import FitContext, TrajectoryModel, register
from tptraj.models.transformer import TPTransformer

XYZ, QUAT = ["x", "y", "z"], ["qx", "qy", "qz", "qw"]


def ensemble_mean(
    predictions: list[pd.DataFrame], orientation_from: list[int] | None = None
) -> pd.DataFrame:
    """The members' mean prediction (TrajectoryRow tables with the same rows in the same
    order): positions averaged, quaternions sign-aligned to the first member's, averaged and
    renormalised; only over the members `orientation_from` lists (default: all)."""
    first = predictions[0]
    for k, other in enumerate(predictions[1:], start=1):
        if not (
            np.array_equal(other["demo_id"].to_numpy(), first["demo_id"].to_numpy())
            and np.array_equal(other["step"].to_numpy(), first["step"].to_numpy())
        ):
            raise ValueError(f"ensemble_mean: prediction {k} has other rows than prediction 0")
    out = first.copy()
    out[XYZ] = np.mean([p[XYZ].to_numpy(np.float64) for p in predictions], axis=0)
    oriented = [predictions[k] for k in (orientation_from or range(len(predictions)))]
    rows = len(out)  # each row's members form one group, the first member first
    quats = np.concatenate([p[QUAT].to_numpy(np.float64) for p in oriented])
    out[QUAT] = quat_mean_grouped(quats, np.tile(np.arange(rows), len(oriented)), rows)
    return out


class _PrefixedLive:
    """The run's DVCLive seen by one member: its metrics get a `member_<k>/` prefix."""

    def __init__(self, live: Any, prefix: str) -> None:
        self._live, self._prefix = live, prefix

    def log_metric(self, name: str, value: Any, **kwargs: Any) -> None:
        self._live.log_metric(self._prefix + name, value, **kwargs)

    def next_step(self) -> None:
        self._live.next_step()


@register
class TPTransformerEnsemble(TrajectoryModel):
    """After fit: `members_`, the fitted TP-Transformers."""

    name = "tp_transformer_ensemble"
    config_class = TransformerEnsembleParams
    trains_on_augmented = True
    config: TransformerEnsembleParams

    def _fit(self, train: DemoSet, val: DemoSet | None, rng: np.random.Generator) -> None:
        ctx = self.fit_context
        seeds = rng.integers(2**62, size=self.config.members)
        self.members_: list[TPTransformer] = []
        for k, seed in enumerate(seeds):
            context = FitContext(
                run_dir=None if ctx.run_dir is None else Path(ctx.run_dir) / f"member_{k}",
                live=None if ctx.live is None else _PrefixedLive(ctx.live, f"member_{k}/"),
                progress=ctx.progress,
                on_epoch_end=ctx.on_epoch_end,
            )
            member = TPTransformer(self.config.member_params(k))
            self.members_.append(member.fit(train, val, np.random.default_rng(seed), context))
        self.resumed_s_ = sum(m.resumed_s_ for m in self.members_)

    def _predict(self, request: DemoSet) -> pd.DataFrame:
        seeing = [k for k, m in enumerate(self.members_) if not m.config.hidden_orientation_types]
        return ensemble_mean([m._predict(request) for m in self.members_], seeing or None)

    def _save_state(self, directory: Path) -> None:
        for k, member in enumerate(self.members_):
            member.save(directory / f"member_{k}")

    def _load_state(self, directory: Path) -> None:
        self.members_ = [
            TPTransformer.load(directory / f"member_{k}") for k in range(self.config.members)
        ]
