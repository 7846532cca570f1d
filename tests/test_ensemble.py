"""tp_transformer_ensemble: the mean of members that differ only in their seed; resume."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch

from schemas.params.transformer import TransformerEnsembleParams, TransformerParams
from tests.test_transformer import TINY, normalised_sets
from tptraj.models.ensemble import TPTransformerEnsemble, ensemble_mean, task_mean_ade
from tptraj.models.protocol import FitContext
from tptraj.models.transformer import TPTransformer

torch.set_num_threads(1)
EPOCHS = 3
MEMBER = {**TINY, "max_epochs": EPOCHS, "dropout": 0.1}


def ensemble(members: int = 2) -> TPTransformerEnsemble:
    return TPTransformerEnsemble(
        TransformerEnsembleParams.model_validate({"members": members, "model": MEMBER})
    )


def test_the_ensemble_predicts_the_mean_of_its_members() -> None:
    train, val = normalised_sets(3, 2)
    request = val.without_trajectories()
    pred = ensemble(2).fit(train, val, np.random.default_rng(3)).predict(request)
    # the same members, trained by hand with the seeds the ensemble draws
    seeds = np.random.default_rng(3).integers(2**62, size=2)
    params = TransformerParams.model_validate(MEMBER)
    alone = [
        TPTransformer(params).fit(train, val, np.random.default_rng(s)).predict(request)
        for s in seeds
    ]
    xyz = ["x", "y", "z"]
    gap = np.abs(alone[0][xyz].to_numpy() - alone[1][xyz].to_numpy()).max()
    assert gap > 1e-3  # the members differ, so the mean is not one of them
    np.testing.assert_allclose(
        pred[xyz].to_numpy(), (alone[0][xyz].to_numpy() + alone[1][xyz].to_numpy()) / 2, atol=1e-9
    )
    # predict() renormalises each member's float32 quaternions in float64 first: ~1e-8 apart
    pd.testing.assert_frame_equal(pred, ensemble_mean(alone), atol=1e-6, rtol=0)


def test_members_with_their_own_overrides_and_the_quaternion_from_those_that_see() -> None:
    train, val = normalised_sets(3, 2)
    request = val.without_trajectories()
    params = TransformerEnsembleParams.model_validate(
        {
            "members": 3,
            "model": MEMBER,
            "member_overrides": [{}, {"hidden_orientation_types": ["cup"]}],
        }
    )
    model = TPTransformerEnsemble(params).fit(train, val, np.random.default_rng(3))
    assert [m.config.hidden_orientation_types for m in model.members_] == [[], ["cup"], []]
    assert [m.config.d_model for m in model.members_] == [MEMBER["d_model"]] * 3
    alone = [m.predict(request) for m in model.members_]
    pred = model.predict(request)
    xyz, quat = ["x", "y", "z"], ["qx", "qy", "qz", "qw"]
    np.testing.assert_allclose(
        pred[xyz].to_numpy(), np.mean([a[xyz].to_numpy() for a in alone], axis=0), atol=1e-9
    )
    # the quaternion: members 0 and 2 only, the one without the cups' orientation left out
    expected = ensemble_mean([alone[0], alone[2]])
    np.testing.assert_allclose(pred[quat].to_numpy(), expected[quat].to_numpy(), atol=1e-6)
    assert np.abs(pred[quat].to_numpy() - ensemble_mean(alone)[quat].to_numpy()).max() > 1e-4


def test_member_overrides_are_checked_when_the_params_load() -> None:
    with pytest.raises(ValueError, match=r"at most `members` \(2\) entries, got 3"):
        TransformerEnsembleParams.model_validate(
            {"members": 2, "model": MEMBER, "member_overrides": [{}, {}, {}]}
        )
    with pytest.raises(
        ValueError, match=r"(?s)member_overrides\[1\]: .*d_modle.*Extra inputs are not permitted"
    ):
        TransformerEnsembleParams.model_validate(
            {"members": 2, "model": MEMBER, "member_overrides": [{}, {"d_modle": 8}]}
        )


def test_ensemble_mean_averages_quaternions_across_the_double_cover() -> None:
    s, c = np.sin(np.pi / 8), np.cos(np.pi / 8)  # 45° about z
    rows = {"demo_id": ["a", "a"], "step": [0, 1], "t": [0.0, 0.08], "y": 0.0, "z": 0.0}
    a = pd.DataFrame({**rows, "x": [0.0, 2.0], "qx": 0.0, "qy": 0.0, "qz": s, "qw": c})
    # b stores the same rotation as −q: a naive mean would cancel to zero
    b = pd.DataFrame({**rows, "x": [4.0, 6.0], "qx": 0.0, "qy": 0.0, "qz": -s, "qw": -c})
    out = ensemble_mean([a, b])
    np.testing.assert_allclose(out["x"], [2.0, 4.0])
    quat = ["qx", "qy", "qz", "qw"]
    np.testing.assert_allclose(out[quat].to_numpy(), a[quat].to_numpy(), atol=1e-12)
    with pytest.raises(ValueError, match="prediction 1 has other rows"):
        ensemble_mean([a, b.iloc[::-1].reset_index(drop=True)])


def test_ensemble_mean_takes_the_quaternion_from_the_members_hiding_no_orientation() -> None:
    rows = {"demo_id": ["a"], "step": [0], "t": [0.0], "x": 0.0, "y": 0.0, "z": 0.0}
    turns = [np.pi / 8, np.pi / 4, 3 * np.pi / 8]  # 45°, 90°, 135° about z
    members = [
        pd.DataFrame({**rows, "qx": 0.0, "qy": 0.0, "qz": np.sin(h), "qw": np.cos(h)})
        for h in turns
    ]
    quat = ["qx", "qy", "qz", "qw"]
    out = ensemble_mean(members, [(), (), ("bolt",)])
    half = 3 * np.pi / 16  # 45° and 90° about z: 67.5° (all three: 90°)
    np.testing.assert_allclose(out[quat].to_numpy(), [[0, 0, np.sin(half), np.cos(half)]])
    # every member hides some orientation: the mean over all of them
    hiding = ensemble_mean(members, [("bolt",)] * 3)
    np.testing.assert_allclose(hiding[quat], ensemble_mean(members)[quat])
    with pytest.raises(ValueError, match=r"one hidden_orientations entry per prediction \(3\)"):
        ensemble_mean(members, [(), ()])


def test_an_interrupted_ensemble_resumes_in_the_member_it_was_training(tmp_path) -> None:
    train, val = normalised_sets(3, 2)
    request = val.without_trajectories()
    full = ensemble(2).fit(train, val, np.random.default_rng(5), FitContext(run_dir=tmp_path / "a"))

    class Interrupt(Exception):
        pass

    calls: list[int] = []

    def interrupt(epoch: int) -> None:
        calls.append(epoch)
        if len(calls) == 5:  # member 1's second epoch
            raise Interrupt

    run = tmp_path / "b"
    with pytest.raises(Interrupt):
        ensemble(2).fit(
            train, val, np.random.default_rng(5), FitContext(run_dir=run, on_epoch_end=interrupt)
        )
    epochs: list[int] = []
    resumed = ensemble(2).fit(
        train, val, np.random.default_rng(5), FitContext(run_dir=run, on_epoch_end=epochs.append)
    )
    assert epochs == [3]  # member 0 was done, member 1 went on from its checkpoint
    assert sorted(p.name for p in run.iterdir()) == ["member_0", "member_1"]
    pd.testing.assert_frame_equal(resumed.predict(request), full.predict(request), atol=0, rtol=0)


class RecordingLive:
    """A DVCLive stand-in that records what is logged, step by step."""

    def __init__(self) -> None:
        self.rows: list[tuple[str, float] | str] = []

    def log_metric(self, name: str, value: float, **_: object) -> None:
        self.rows.append((name, value))

    def next_step(self) -> None:
        self.rows.append("next_step")


def mixed_ensemble(parallel: int, members: int = 3) -> TPTransformerEnsemble:
    return TPTransformerEnsemble(
        TransformerEnsembleParams.model_validate(
            {
                "members": members,
                "model": {**MEMBER, "attention_dropout": 0.1},
                "member_overrides": [{}, {"hidden_orientation_types": ["cup"]}],
                "parallel_members": parallel,
            }
        )
    )


def test_members_trained_at_once_are_the_members_trained_one_after_the_other() -> None:
    train, val = normalised_sets(3, 2)
    request = val.without_trajectories()
    live_one, live_all = RecordingLive(), RecordingLive()
    one = mixed_ensemble(1).fit(train, val, np.random.default_rng(3), FitContext(live=live_one))
    torch.set_num_threads(2)
    try:
        at_once = mixed_ensemble(3).fit(
            train, val, np.random.default_rng(3), FitContext(live=live_all)
        )
        assert torch.get_num_threads() == 2  # restored after the members' one thread each
    finally:
        torch.set_num_threads(1)
    # each member draws its own dropout masks: no thread's draws shift another's
    for a, b in zip(one.members_, at_once.members_, strict=True):
        for name, weight in a.net_.state_dict().items():
            assert torch.equal(weight, b.net_.state_dict()[name]), name
    pd.testing.assert_frame_equal(at_once.predict(request), one.predict(request), atol=0, rtol=0)
    # the same curves, member after member
    assert live_all.rows == live_one.rows
    assert live_one.rows.count("next_step") == 3 * EPOCHS
    names = [row[0] for row in live_one.rows if isinstance(row, tuple)]
    assert names[0].startswith("member_0/") and names[-1].startswith("member_2/")


def test_a_member_failing_stops_the_others_and_the_ensemble_resumes(tmp_path) -> None:
    train, val = normalised_sets(3, 2)
    request = val.without_trajectories()
    full = mixed_ensemble(3).fit(train, val, np.random.default_rng(5))

    class Interrupt(Exception):
        pass

    calls: list[int] = []

    def interrupt(epoch: int) -> None:
        calls.append(epoch)
        if len(calls) == 2:
            raise Interrupt

    run = tmp_path / "run"
    with pytest.raises(Interrupt):
        mixed_ensemble(3).fit(
            train, val, np.random.default_rng(5), FitContext(run_dir=run, on_epoch_end=interrupt)
        )
    assert torch.get_num_threads() == 1
    # after the failure the other members stop at their next epoch's end, before the callback
    assert len(calls) <= 3, calls
    epochs: list[int] = []
    resumed = mixed_ensemble(3).fit(
        train, val, np.random.default_rng(5), FitContext(run_dir=run, on_epoch_end=epochs.append)
    )
    assert len(epochs) < 3 * EPOCHS  # the checkpointed epochs were not redone
    pd.testing.assert_frame_equal(resumed.predict(request), full.predict(request), atol=0, rtol=0)


def projected_ensemble(residual: float, choose: list[float] | None = None) -> TPTransformerEnsemble:
    hull = {"position_residual": residual, "orientation_residual": 0.0, "quaternion_weight": 2.0}
    return TPTransformerEnsemble(
        TransformerEnsembleParams.model_validate(
            {
                "members": 2,
                "model": {**MEMBER, "hull_projection": hull},
                "choose_position_residual": choose or [],
            }
        )
    )


def test_the_hull_residual_is_chosen_on_the_validation_demos(tmp_path) -> None:
    train, val = normalised_sets(4, 3)
    request, truth = val.without_trajectories(), val.to_world()
    run = tmp_path / "run"  # every fit below resumes the same two finished members
    candidates = [0.0, 0.5, 1.0]
    fixed = {
        r: projected_ensemble(r).fit(train, val, np.random.default_rng(3), FitContext(run_dir=run))
        for r in candidates
    }
    expected = {r: task_mean_ade(m.predict(truth), truth) for r, m in fixed.items()}
    assert max(expected.values()) - min(expected.values()) > 1e-3  # the choice matters here
    # residual 1 keeps every position: the score of the members' unprojected mean
    plain = ensemble(2).fit(train, val, np.random.default_rng(3), FitContext(run_dir=run))
    np.testing.assert_allclose(expected[1.0], task_mean_ade(plain.predict(truth), truth))
    best = min(expected, key=expected.__getitem__)

    live = RecordingLive()
    chosen = projected_ensemble(0.5, candidates).fit(
        train, val, np.random.default_rng(3), FitContext(run_dir=run, live=live)
    )
    assert chosen.position_residual_ == best
    assert list(chosen.position_residual_scores_) == candidates
    np.testing.assert_allclose(
        list(chosen.position_residual_scores_.values()), list(expected.values())
    )
    assert [m.config.hull_projection.position_residual for m in chosen.members_] == [best] * 2  # type: ignore[union-attr]
    assert ("hull_position_residual", best) in live.rows
    pd.testing.assert_frame_equal(chosen.predict(request), fixed[best].predict(request))

    chosen.save(tmp_path / "m")
    loaded = TPTransformerEnsemble.load(tmp_path / "m")
    assert loaded.position_residual_ == best
    assert loaded.position_residual_scores_ == chosen.position_residual_scores_
    pd.testing.assert_frame_equal(
        loaded.predict(request), chosen.predict(request), check_exact=True
    )
    # a model without a choice saved over it leaves no stale record
    fixed[0.0].save(tmp_path / "m")
    assert not (tmp_path / "m" / "hull_choice.json").exists()
    assert TPTransformerEnsemble.load(tmp_path / "m").position_residual_ is None
    # without validation demos nothing is chosen, and the fit says so
    with pytest.warns(UserWarning, match="choose_position_residual needs validation demos"):
        alone = projected_ensemble(0.5, candidates).fit(
            train, None, np.random.default_rng(3), FitContext(run_dir=tmp_path / "noval")
        )
    assert alone.position_residual_ is None
    assert [m.config.hull_projection.position_residual for m in alone.members_] == [0.5] * 2  # type: ignore[union-attr]


def test_a_residual_choice_needs_every_member_projected_and_distinct_candidates() -> None:
    hull = {"position_residual": 0.25}
    with pytest.raises(ValueError, match=r"members \[1\] have none"):
        TransformerEnsembleParams.model_validate(
            {
                "members": 2,
                "model": {**MEMBER, "hull_projection": hull},
                "member_overrides": [{}, {"hull_projection": None}],
                "choose_position_residual": [0.25, 1.0],
            }
        )
    with pytest.raises(ValueError, match=r"expected distinct values, got \[0.5, 0.5\]"):
        TransformerEnsembleParams.model_validate(
            {
                "members": 2,
                "model": {**MEMBER, "hull_projection": hull},
                "choose_position_residual": [0.5, 0.5],
            }
        )
    with pytest.raises(ValueError, match="less than or equal to 1"):
        TransformerEnsembleParams.model_validate(
            {
                "members": 2,
                "model": {**MEMBER, "hull_projection": hull},
                "choose_position_residual": [1.5],
            }
        )
