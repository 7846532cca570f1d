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
members it was training) and logs to the run's DVCLive as `member_<k>/<metric>`. The saved
model is the ensemble's config and stats plus one ordinary TP-Transformer per member in
`member_<k>/`.

With `parallel_members` p > 1, p members train at once in threads, each with one intra-op
thread (torch computes in the calling thread and releases the GIL inside its kernels, and
each network draws its dropout masks from its own generator, so a member's weights do not
depend on which others train beside it). Their curves reach DVCLive when all have finished,
member after member, as one-at-a-time training logs them; `on_epoch_end` is called from the
member's thread. When one member fails, the others stop at their next epoch's end.

With `choose_position_residual`, the trained members' hull position residual is then chosen
on the validation demos: each candidate's ensemble prediction is scored by the protocol's
ADE and the best is written into every member's `hull_projection` (and `hull_choice.json`).
On few demos the hull holds less of a new scene's path, so a larger residual suits them.
"""

from __future__ import annotations

import threading
import warnings
from collections.abc import Sequence
from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch
from pydantic import BaseModel

from schemas.params.transformer import TransformerEnsembleParams
from schemas.runs import HullChoiceRecord, ResidualScore
from tptraj import io
from tptraj.data import DemoSet
from tptraj.geometry import quat_mean_grouped
from tptraj.metrics import score_demos
from tptraj.models.protocol import FitContext, TrajectoryModel, register
from tptraj.models.transformer import TPTransformer
from tptraj.models.transformer.policy import log_history

XYZ, QUAT = ["x", "y", "z"], ["qx", "qy", "qz", "qw"]


def ensemble_mean(
    predictions: list[pd.DataFrame], hidden_orientations: Sequence[Sequence[str]] = ()
) -> pd.DataFrame:
    """The members' mean prediction (TrajectoryRow tables with the same rows in the same
    order): positions averaged, quaternions sign-aligned to the first member's, averaged and
    renormalised. hidden_orientations: each member's `hidden_orientation_types` (empty: every
    member sees every orientation); the quaternion is the mean over the members that hide
    none, or over all of them where every member hides some."""
    first = predictions[0]
    for k, other in enumerate(predictions[1:], start=1):
        if not (
            np.array_equal(other["demo_id"].to_numpy(), first["demo_id"].to_numpy())
            and np.array_equal(other["step"].to_numpy(), first["step"].to_numpy())
        ):
            raise ValueError(f"ensemble_mean: prediction {k} has other rows than prediction 0")
    out = first.copy()
    out[XYZ] = np.mean([p[XYZ].to_numpy(np.float64) for p in predictions], axis=0)
    if hidden_orientations and len(hidden_orientations) != len(predictions):
        raise ValueError(
            f"ensemble_mean: expected one hidden_orientations entry per prediction "
            f"({len(predictions)}), got {len(hidden_orientations)}"
        )
    seeing = [k for k, hidden in enumerate(hidden_orientations) if not hidden]
    oriented = [predictions[k] for k in (seeing or range(len(predictions)))]
    rows = len(out)  # each row's members form one group, the first member first
    quats = np.concatenate([p[QUAT].to_numpy(np.float64) for p in oriented])
    out[QUAT] = quat_mean_grouped(quats, np.tile(np.arange(rows), len(oriented)), rows)
    return out


def task_mean_ade(predictions: pd.DataFrame, truth: DemoSet) -> float:
    """The assembly protocol's ADE (mm): each demo's mean position error, averaged per task,
    then over the tasks. predictions: TrajectoryRow table of `truth`'s demos and steps, in
    world mm; truth: a world-unit DemoSet with trajectories."""
    per_demo = score_demos(predictions, truth)
    return float(per_demo.groupby("task")["ade_mm"].mean().mean())


class _Stopped(Exception):
    """Raised in a member's thread at an epoch's end once another member has failed."""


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

    def __init__(self, config: BaseModel | None = None) -> None:
        super().__init__(config)
        # the validation ADE (mm) of each candidate residual, after a choice was made
        self.position_residual_scores_: dict[float, float] = {}

    def _fit(self, train: DemoSet, val: DemoSet | None, rng: np.random.Generator) -> None:
        ctx, n = self.fit_context, self.config.members
        seeds = rng.integers(2**62, size=n)
        parallel = min(self.config.parallel_members, n)
        stopping = threading.Event()

        def on_epoch_end(epoch: int) -> None:
            if stopping.is_set():
                raise _Stopped
            if ctx.on_epoch_end is not None:
                ctx.on_epoch_end(epoch)

        def fit_member(k: int) -> TPTransformer:
            live = None if ctx.live is None or parallel > 1 else self._member_live(k)
            context = FitContext(
                run_dir=None if ctx.run_dir is None else Path(ctx.run_dir) / f"member_{k}",
                live=live,
                progress=ctx.progress,
                on_epoch_end=on_epoch_end,
            )
            member = TPTransformer(self.config.member_params(k))
            return member.fit(train, val, np.random.default_rng(seeds[k]), context)

        if parallel == 1:
            self.members_: list[TPTransformer] = [fit_member(k) for k in range(n)]
        else:
            threads = torch.get_num_threads()
            torch.set_num_threads(1)
            try:
                with ThreadPoolExecutor(parallel, thread_name_prefix=self.name) as pool:
                    futures = [pool.submit(fit_member, k) for k in range(n)]
                    try:
                        wait(futures, return_when=FIRST_EXCEPTION)
                    finally:  # a failed member, or an interrupt here: the others stop too
                        failed = [f for f in futures if f.done() and f.exception() is not None]
                        if failed or not all(f.done() for f in futures):
                            stopping.set()
                            for future in futures:
                                future.cancel()
                    if failed:
                        failed[0].result()  # re-raises the first failed member's exception
                    self.members_ = [f.result() for f in futures]
            finally:
                torch.set_num_threads(threads)
            if ctx.live is not None:
                for k, member in enumerate(self.members_):
                    log_history(self._member_live(k), member.history_)
        self.resumed_s_ = sum(m.resumed_s_ for m in self.members_)
        self.position_residual_scores_ = {}
        if self.config.choose_position_residual:
            if val is None or not len(val):
                warnings.warn(
                    f"{self.name}: choose_position_residual needs validation demos, got none; "
                    "the members keep their configured hull position residual",
                    stacklevel=2,
                )
                return
            self._choose_position_residual(val)
            if ctx.live is not None:
                ctx.live.log_metric("hull_position_residual", self.position_residual_, plot=False)

    def _choose_position_residual(self, val: DemoSet) -> None:
        """Every member's hull position residual set to the candidate whose ensemble
        prediction of `val` (normalised, with trajectories) has the lowest protocol ADE."""
        assert self.stats_ is not None
        truth = val.to_world()
        request = val.without_trajectories()
        scores = {}
        for residual in self.config.choose_position_residual:
            self._set_position_residual(residual)
            scores[residual] = task_mean_ade(self._to_units(self._predict(request), None), truth)
        best = min(scores, key=scores.__getitem__)  # the first of equal scores
        self._set_position_residual(best)
        self.position_residual_scores_ = scores

    def _set_position_residual(self, residual: float) -> None:
        for member in self.members_:
            hull = member.config.hull_projection
            assert hull is not None  # the params check it
            member.config = member.config.model_copy(
                update={"hull_projection": hull.model_copy(update={"position_residual": residual})}
            )

    @property
    def position_residual_(self) -> float | None:
        """The chosen hull position residual (None: no choice was made)."""
        if not self.position_residual_scores_:
            return None
        hull = self.members_[0].config.hull_projection
        return None if hull is None else hull.position_residual

    def _member_live(self, k: int) -> _PrefixedLive:
        return _PrefixedLive(self.fit_context.live, f"member_{k}/")

    def _predict(self, request: DemoSet) -> pd.DataFrame:
        return ensemble_mean(
            [m._predict(request) for m in self.members_],
            [m.config.hidden_orientation_types for m in self.members_],
        )

    def _save_state(self, directory: Path) -> None:
        for k, member in enumerate(self.members_):
            member.save(directory / f"member_{k}")  # its config holds the chosen residual
        choice = directory / HullChoiceRecord.FILE
        if self.position_residual_ is not None:
            scores = self.position_residual_scores_.items()
            record = HullChoiceRecord(
                position_residual=self.position_residual_,
                candidates=[ResidualScore(position_residual=r, val_ade_mm=s) for r, s in scores],
            )
            io.write_record(record, choice)
        elif choice.exists():  # a stale choice must not describe this model
            choice.unlink()

    def _load_state(self, directory: Path) -> None:
        self.members_ = [
            TPTransformer.load(directory / f"member_{k}") for k in range(self.config.members)
        ]
        choice = directory / HullChoiceRecord.FILE
        self.position_residual_scores_ = {}
        if choice.exists():
            record = io.read_record(choice, HullChoiceRecord)
            self.position_residual_scores_ = {
                c.position_residual: c.val_ade_mm for c in record.candidates
            }
