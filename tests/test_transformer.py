"""TP-Transformer: architecture (thesis §3.4), invariances, masking, learning, persistence.

The tiny synthetic tasks below also serve test_train_stage.py and the benchmark's fallback.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from pydantic import ValidationError

from schemas.params.transformer import TransformerParams
from tptraj.data import POSE, DemoSet, trajectories_frame
from tptraj.geometry import quat_about_axis, quat_multiply, quat_rotate, quat_slerp
from tptraj.models.protocol import REGISTRY, FitContext
from tptraj.models.transformer import (
    TPTransformer,
    TPTransformerNet,
    count_parameters,
    modeling,
    policy,
)
from tptraj.models.transformer.configuration import NetworkConfig, Vocabulary
from tptraj.models.transformer.modeling import DecoderLayer, EncoderLayer, sinusoidal_encoding
from tptraj.models.transformer.policy import ade_per_demo, encode, vocabulary_of
from tptraj.prep.normalise import fit_stats

torch.set_num_threads(1)
QUAT = ["qx", "qy", "qz", "qw"]

UP = np.array([0.0, 1.0, 0.0])
TASKS = {  # task -> (objects in the scene, n_steps): different lengths and object counts
    "pick": (("cup", "block"), 12),
    "stack": (("cup", "block", "plate"), 16),
}
TINY: dict[str, object] = {
    "d_model": 16,
    "n_heads": 2,
    "n_encoder_layers": 1,
    "n_decoder_layers": 1,
    "d_ff": 32,
    "dropout": 0.0,
    "batch_size": 4,
    "checkpoint_every": 1,
}


def synthetic_demos(
    n_per_task: int,
    rng: np.random.Generator,
    split: str = "train",
    orientation: bool = True,
    prefix: str = "d",
    lengths: dict[str, int] | None = None,
) -> DemoSet:
    """World-mm demos: the gripper goes from the cup's handle to a point beside the last
    object, turning from the cup's yaw to that object's yaw (scalar-last quaternions).
    `lengths` overrides the tasks' step counts."""
    index, scenes, ids, poses = [], [], [], {}
    for task, (objects, default_steps) in TASKS.items():
        steps = (lengths or {}).get(task, default_steps)
        for k in range(n_per_task):
            demo = f"{prefix}{task}{k:03d}"
            xyz = np.array([-1700.0, -400.0, -1650.0]) + rng.uniform(-150, 150, (len(objects), 3))
            xyz[:, 1] = -400.0
            q = quat_about_axis(UP, rng.uniform(-np.pi, np.pi, len(objects)))
            for name, p, qi in zip(objects, xyz, q, strict=True):
                scenes.append(
                    {
                        "demo_id": demo,
                        "individual": f"{name}1",
                        "object_type": name,
                        "x": p[0],
                        "y": p[1],
                        "z": p[2],
                        "qx": qi[0],
                        "qy": qi[1],
                        "qz": qi[2],
                        "qw": qi[3],
                        "has_orientation": orientation,
                        "fit_rms_mm": 0.5,
                        "n_markers": 4,
                        "n_frames": 10,
                    }
                )
            s = np.linspace(0.0, 1.0, steps)
            start = xyz[0] + quat_rotate(q[0], np.array([60.0, 0.0, 0.0]))
            goal = xyz[-1] + quat_rotate(q[-1], np.array([0.0, 0.0, 40.0]))
            blend = (0.5 - 0.5 * np.cos(np.pi * s))[:, None]
            p = start + blend * (goal - start) + np.sin(np.pi * s)[:, None] * 120.0 * UP
            qq = (
                quat_slerp(np.broadcast_to(q[0], (steps, 4)), np.broadcast_to(q[-1], (steps, 4)), s)
                if orientation
                else np.tile([0.0, 0.0, 0.0, 1.0], (steps, 1))
            )
            poses[demo] = np.hstack([p, qq])
            ids.append(demo)
            index.append(
                {
                    "demo_id": demo,
                    "task": task,
                    "n_steps": steps,
                    "split": split,
                    "source": "simulate",
                    "source_demo": demo,
                    "has_orientation": orientation,
                }
            )
    traj = pd.concat(
        [trajectories_frame([d], poses[d][None], 12.5) for d in ids], ignore_index=True
    )
    return DemoSet(index=pd.DataFrame(index), scenes=pd.DataFrame(scenes), trajectories=traj)


def normalised_sets(
    n_train: int, n_val: int, seed: int = 0, orientation: bool = True
) -> tuple[DemoSet, DemoSet]:
    rng = np.random.default_rng(seed)
    train = synthetic_demos(n_train, rng, "train", orientation, "t")
    val = synthetic_demos(n_val, rng, "val", orientation, "v")
    assert train.trajectories is not None
    stats = fit_stats(train.trajectories)
    return train.to_normalised(stats), val.to_normalised(stats)


def tiny_model(**overrides: object) -> TPTransformer:
    return TPTransformer(TransformerParams.model_validate({**TINY, "max_epochs": 3, **overrides}))


def weights(model: TPTransformer) -> dict[str, torch.Tensor]:
    return {k: v.clone() for k, v in model.net_.state_dict().items()}


# --- architecture --------------------------------------------------------------------------


def test_thesis_preset_has_the_thesis_size_and_structure() -> None:
    params = TransformerParams(preset="thesis")
    assert (
        params.d_model,
        params.n_heads,
        params.n_encoder_layers,
        params.n_decoder_layers,
        params.d_ff,
        params.dropout,
        params.lr,
        params.lr_schedule,
    ) == (32, 8, 3, 3, 2048, 0.2, 1e-3, "constant")
    # the thesis's data: cup, pitcher, teabag... — its 838,663 implies a 12-wide token
    vocab = Vocabulary.from_data(["a", "b", "c"], ["t1", "t2"], 150, 12.5)
    net = TPTransformerNet(NetworkConfig.from_params(params, vocab))
    assert vocab.token_width == 7 + 4 + 2 == 13
    assert count_parameters(net) == 838_016 + (13 + 1) * 32 + 33 * 7 == 838_695
    # vocabulary effect: 32 parameters per one-hot column; the thesis figure is inside the range
    assert abs(count_parameters(net) - 838_663) == 32
    assert sum(isinstance(m, EncoderLayer) for m in net.modules()) == 3
    assert sum(isinstance(m, DecoderLayer) for m in net.modules()) == 3
    # one shared input layer for objects and gripper steps; head to a 7-d pose
    assert [
        n
        for n, m in net.named_modules()
        if isinstance(m, torch.nn.Linear) and m.in_features == vocab.token_width
    ] == ["embed"]
    assert net.head.out_features == 7


def test_sinusoidal_encoding_is_eq_3_6() -> None:
    pe = sinusoidal_encoding(5, 8)
    pos, i = 3, 1
    assert pe[pos, 2 * i] == pytest.approx(np.sin(pos / 10000 ** (2 * i / 8)), abs=1e-6)
    assert pe[pos, 2 * i + 1] == pytest.approx(np.cos(pos / 10000 ** (2 * i / 8)), abs=1e-6)


@pytest.mark.parametrize("p", [0.1, 0.2, 0.5])
def test_dropout_zeroes_a_fraction_p_of_the_entries_independently_and_keeps_the_mean(
    p: float,
) -> None:
    torch.manual_seed(0)
    n = 400_000
    y = modeling.dropout(torch.ones(n), p, training=True)
    dropped = y == 0
    kept = 1 / (1 - round(p * 32768) / 32768)  # p on a 2^-15 grid
    assert torch.equal(y[~dropped], torch.full_like(y[~dropped], kept))
    sigma = (p * (1 - p) / n) ** 0.5
    assert abs(float(dropped.float().mean()) - p) < 5 * sigma
    assert abs(float(y.mean()) - 1) < 5 * sigma * kept
    # one 64-bit draw serves 4 consecutive entries: each lane must be fair, and lanes
    # (and neighbouring words) independent
    lanes = dropped.view(-1, 4).float()
    lane_sigma = 5 * (p * (1 - p) / (n / 4)) ** 0.5
    assert (lanes.mean(dim=0) - p).abs().max() < lane_sigma
    for a, b in [(0, 1), (2, 3), (3, 4)]:
        both = float((dropped[a::4][: n // 4 - 1] & dropped[b::4][: n // 4 - 1]).float().mean())
        assert abs(both - p * p) < 5 * (p * p * (1 - p * p) / (n / 4)) ** 0.5


def test_dropout_is_seeded_by_torch_and_off_outside_training() -> None:
    x = torch.randn(3, 50, 16)
    torch.manual_seed(5)
    a = modeling.dropout(x, 0.3, training=True)
    torch.manual_seed(5)
    assert torch.equal(a, modeling.dropout(x, 0.3, training=True))
    assert not torch.equal(a, modeling.dropout(x, 0.3, training=True))
    assert modeling.dropout(x, 0.3, training=False) is x
    assert modeling.dropout(x, 0.0, training=True) is x
    layer = modeling.Dropout(0.3).eval()
    assert layer(x) is x and "p=0.3" in repr(layer)


def test_training_attention_without_its_dropout_equals_the_fused_kernel(monkeypatch) -> None:
    # the explicit softmax path that training with dropout > 0 takes (masks included)
    torch.manual_seed(0)
    attn = modeling.Attention(16, 4, dropout=0.1)
    x, ctx = torch.randn(3, 7, 16), torch.randn(3, 5, 16)
    allowed = torch.rand(3, 1, 5) > 0.4
    allowed[:, :, 0] = True  # every query keeps a key
    causal = torch.ones(7, 7, dtype=torch.bool).tril()[None].expand(3, -1, -1)
    fused = [attn.eval()(x, ctx, allowed), attn(x, x, causal), attn(x, ctx, None)]
    monkeypatch.setattr(modeling, "dropout", lambda t, p, training, generator: t)
    attn.train()
    explicit = [attn(x, ctx, allowed), attn(x, x, causal), attn(x, ctx, None)]
    for a, b in zip(fused, explicit, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)


def test_attention_dropout_sets_the_attention_weights_rate_apart_from_the_rest() -> None:
    vocab = Vocabulary.from_data(["a", "b"], ["t1"], 20, 12.5)

    def rates(net: TPTransformerNet) -> tuple[set[float], set[float]]:
        attention = {m.dropout for m in net.modules() if isinstance(m, modeling.Attention)}
        return attention, {m.p for m in net.modules() if isinstance(m, modeling.Dropout)}

    params = TransformerParams(dropout=0.2, attention_dropout=0.0)
    assert rates(TPTransformerNet(NetworkConfig.from_params(params, vocab))) == ({0.0}, {0.2})
    default = NetworkConfig.from_params(TransformerParams(dropout=0.2), vocab)
    assert rates(TPTransformerNet(default)) == ({0.2}, {0.2})
    # a network config saved before the field existed loads with the attention rate = dropout
    saved = {k: v for k, v in default.to_json().items() if k != "attention_dropout"}
    assert NetworkConfig(**saved).attention_p == 0.2


def test_registered_and_presets_override() -> None:
    # REGISTRY, not get_model_class: the latter imports every model module of the project
    assert REGISTRY["tp_transformer"] is TPTransformer
    p = TransformerParams(preset="thesis", max_epochs=7)
    assert p.max_epochs == 7 and p.d_ff == 2048
    with pytest.raises(ValueError, match="divisible"):
        TransformerParams(d_model=30, n_heads=4)


# --- invariance and masking ----------------------------------------------------------------


def test_object_order_does_not_change_the_prediction() -> None:
    train, val = normalised_sets(3, 2)
    model = tiny_model(max_epochs=2).fit(train, val, np.random.default_rng(0))
    shuffled = DemoSet(
        val.index,
        val.scenes.sample(frac=1.0, random_state=3).reset_index(drop=True),
        None,
        val.stats,
    )
    a = model.predict(val.without_trajectories())
    b = model.predict(shuffled)
    diff = np.abs(
        a[["x", "y", "z", "qx", "qy", "qz", "qw"]].to_numpy()
        - b[["x", "y", "z", "qx", "qy", "qz", "qw"]].to_numpy()
    ).max()
    assert diff < 1e-5


@pytest.mark.parametrize("stride", [1, 3])
def test_padded_positions_change_neither_loss_nor_valid_outputs(stride: int) -> None:
    train, _ = normalised_sets(2, 1)
    vocab = vocabulary_of(train)
    batch = encode(train, vocab)
    assert batch.targets is not None
    # two tasks of 12 and 16 steps with 2 and 3 objects: both kinds of padding occur
    assert (~batch.step_mask).any() and (~batch.object_mask).any()
    torch.manual_seed(0)
    params = TransformerParams.model_validate({**TINY, "decoder_stride": stride})
    net = TPTransformerNet(NetworkConfig.from_params(params, vocab)).eval()

    def run(
        objects: torch.Tensor, queries: torch.Tensor, targets: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        pred = net(objects, batch.object_mask, queries, batch.step_mask)
        return pred, ade_per_demo(pred, targets, batch.step_mask, batch.orientation)

    pred0, loss0 = run(batch.objects, batch.queries, batch.targets)
    gen = torch.Generator().manual_seed(1)
    objects, queries, targets = batch.objects.clone(), batch.queries.clone(), batch.targets.clone()
    objects[~batch.object_mask] = torch.randn(objects[~batch.object_mask].shape, generator=gen)
    queries[~batch.step_mask] = torch.randn(queries[~batch.step_mask].shape, generator=gen)
    targets[~batch.step_mask] = 1e3
    pred1, loss1 = run(objects, queries, targets)
    valid = batch.step_mask
    assert torch.equal(pred0[valid], pred1[valid])
    assert torch.equal(loss0, loss1)
    # and the check has teeth: a real object changes the valid outputs
    objects[0, 0, 0] += 1.0
    assert not torch.allclose(run(objects, queries, targets)[0][valid], pred0[valid])


def test_decoder_stride_interpolates_between_anchors_whatever_the_batch() -> None:
    train, _ = normalised_sets(2, 1)
    vocab = vocabulary_of(train)
    batch = encode(train, vocab)
    torch.manual_seed(0)
    params = TransformerParams.model_validate({**TINY, "decoder_stride": 3})
    net = TPTransformerNet(NetworkConfig.from_params(params, vocab)).eval()
    assert [net.n_anchors(n) for n in (1, 3, 4, 12, 16)] == [1, 2, 2, 5, 6]
    with torch.no_grad():
        hidden = net.head.weight.clone()
        net.head.weight.copy_(torch.randn(hidden.shape))  # a head that is not all zero
        pred = net(batch.objects, batch.object_mask, batch.queries, batch.step_mask)
    # positions (no prior: the head's output) are linear between anchors 0, 3, 6, ...
    p = pred[..., :3]
    assert torch.allclose(p[:, 1], (2 * p[:, 0] + p[:, 3]) / 3, atol=1e-6)
    assert torch.allclose(p[:, 5], (p[:, 3] + 2 * p[:, 6]) / 3, atol=1e-6)
    assert not torch.allclose(p[:, 3], p[:, 0], atol=1e-3)  # the anchors differ
    # a 12-step demo (anchors up to step 12) gives the same steps alone as beside 16-step ones
    short = int(torch.nonzero(batch.step_mask.sum(1) == 12)[0])
    with torch.no_grad():
        alone = net(
            batch.objects[short : short + 1, :2],
            batch.object_mask[short : short + 1, :2],
            batch.queries[short : short + 1, :12],
            batch.step_mask[short : short + 1, :12],
        )
    assert bool(batch.object_mask[short, :2].all()) and not bool(batch.object_mask[short, 2])
    assert torch.allclose(alone[0], pred[short, :12], atol=1e-6)


def test_orientation_weight_scales_only_the_quaternion_term() -> None:
    target = torch.zeros(1, 2, 7)
    target[..., 6] = 1.0
    step_mask, orientation = torch.ones(1, 2, dtype=torch.bool), torch.ones(1, dtype=torch.bool)
    pred = target.clone()
    pred[0, :, 0] = 0.3  # ‖Δp‖ = 0.3 at both steps
    pred[0, :, 3] = 0.4  # ‖Δq‖ = 0.4 (unnormalised on purpose: the loss sees raw outputs)
    thesis = ade_per_demo(pred, target, step_mask, orientation)
    heavy = ade_per_demo(pred, target, step_mask, orientation, orientation_weight=2.0)
    assert float(thesis[0]) == pytest.approx(0.5, abs=1e-5)  # sqrt(0.09 + 0.16)
    assert float(heavy[0]) == pytest.approx((0.09 + 4 * 0.16) ** 0.5, abs=1e-5)
    separate = ade_per_demo(pred, target, step_mask, orientation, 2.0, "separate")
    assert float(separate[0]) == pytest.approx(0.3 + 2 * 0.4, abs=1e-5)  # ‖Δp‖ + w‖Δq‖
    without = ade_per_demo(pred, target, step_mask, ~orientation, 2.0, "separate")
    assert float(without[0]) == pytest.approx(0.3, abs=1e-5)  # position-only demo
    pred[0, :, 3] = 0.0  # no orientation error: the weight changes nothing
    assert torch.allclose(
        ade_per_demo(pred, target, step_mask, orientation, orientation_weight=5.0),
        ade_per_demo(pred, target, step_mask, orientation),
    )


def test_position_only_data_ignores_quaternions() -> None:
    train, val = normalised_sets(2, 1, orientation=False)
    batch = encode(train, vocabulary_of(train))
    assert torch.all(batch.objects[..., 3:7] == 0)  # no orientation information enters
    pred = torch.zeros(batch.targets.shape) if batch.targets is not None else None
    assert pred is not None and batch.targets is not None
    pred[..., :3] = batch.targets[..., :3]
    pred[..., 3:] = torch.tensor([1.0, 0.0, 0.0, 0.0])  # wrong, but it must not count
    assert float(ade_per_demo(pred, batch.targets, batch.step_mask, batch.orientation).max()) < 1e-5
    model = tiny_model(max_epochs=1).fit(train, val, np.random.default_rng(0))
    out = model.predict(val.without_trajectories())
    assert np.allclose(out[["qx", "qy", "qz", "qw"]].to_numpy(), [0, 0, 0, 1])


# --- learning, resume, persistence ---------------------------------------------------------


def test_two_demos_are_overfit() -> None:
    rng = np.random.default_rng(5)
    world = synthetic_demos(1, rng)
    assert world.trajectories is not None
    stats = fit_stats(world.trajectories)
    train = world.to_normalised(stats)
    model = TPTransformer(
        TransformerParams.model_validate(
            {
                **TINY,
                "d_model": 32,
                "d_ff": 64,
                "lr": 1e-2,
                "warmup_epochs": 5,
                "max_epochs": 300,
                "patience": 300,
            }
        )
    )
    model.fit(train, train, np.random.default_rng(0))
    curve = [float(h["val_ade_mm"] or np.nan) for h in model.history_]
    best, first = min(curve), curve[0]
    # ~9 mm demo-to-demo spread of the scale; overfitting two demos gets far below it
    assert best < 0.03 * first and best < 3.0, (first, best)
    pred = model.predict(world.without_trajectories())
    err = pd.Series(
        np.linalg.norm(
            pred[["x", "y", "z"]].to_numpy() - world.trajectories[["x", "y", "z"]].to_numpy(),
            axis=1,
        )
    )
    per_demo = err.groupby(pred["demo_id"].to_numpy()).mean()
    assert per_demo.mean() == pytest.approx(best, rel=1e-3)  # world mm, like the metric


@pytest.mark.parametrize("k", [1, 5])
def test_resume_after_interruption_gives_the_uninterrupted_weights(
    tmp_path, monkeypatch, k: int
) -> None:
    train, val = normalised_sets(3, 2)
    n = 3
    full = tiny_model(max_epochs=2 * n, dropout=0.1, patience=100, average_best_epochs=k)
    full.fit(train, val, np.random.default_rng(7), FitContext(run_dir=tmp_path / "a"))

    class Interrupt(Exception):
        pass

    def interrupt(epoch: int) -> None:
        if epoch == n:
            raise Interrupt

    run = tmp_path / "b"
    with pytest.raises(Interrupt):
        tiny_model(max_epochs=2 * n, dropout=0.1, patience=100, average_best_epochs=k).fit(
            train, val, np.random.default_rng(7), FitContext(run_dir=run, on_epoch_end=interrupt)
        )
    # k = 5 of 6 epochs keeps some from before the interruption: the checkpoint must hold them
    resumed = tiny_model(max_epochs=2 * n, dropout=0.1, patience=100, average_best_epochs=k)
    epochs: list[int] = []
    resumed.fit(
        train, val, np.random.default_rng(7), FitContext(run_dir=run, on_epoch_end=epochs.append)
    )
    assert epochs == list(range(n + 1, 2 * n + 1))  # it continued, it did not restart
    w_full, w_res = weights(full), weights(resumed)
    assert all(torch.equal(w_full[k], w_res[k]) for k in w_full)
    for key in ("train_loss", "val_ade_mm", "val_ndq", "lr"):
        assert [h[key] for h in full.history_] == [h[key] for h in resumed.history_], key
    # a changed config does not resume someone else's run
    other: list[int] = []
    tiny_model(max_epochs=2, lr=5e-3).fit(
        train, val, np.random.default_rng(7), FitContext(run_dir=run, on_epoch_end=other.append)
    )
    assert other == [1, 2]
    # the same code and config find that run finished: nothing to train
    same: list[int] = []
    tiny_model(max_epochs=2, lr=5e-3).fit(
        train, val, np.random.default_rng(7), FitContext(run_dir=run, on_epoch_end=same.append)
    )
    assert same == []
    # other code with the same config (e.g. an edited training loop) trains afresh
    monkeypatch.setattr(policy, "CODE_VERSION", "edited")
    rerun: list[int] = []
    tiny_model(max_epochs=2, lr=5e-3).fit(
        train, val, np.random.default_rng(7), FitContext(run_dir=run, on_epoch_end=rerun.append)
    )
    assert rerun == [1, 2]


@pytest.mark.parametrize(
    "edited",
    [
        "tptraj.models.transformer.configuration",
        "tptraj.models.transformer.modeling",
        "tptraj.models.transformer.policy",
        # they score the validation predictions that choose the kept epochs (select_epoch)
        "tptraj.models.hull",
        "tptraj.geometry",
    ],
)
def test_an_edit_to_the_code_that_trains_changes_the_code_version(monkeypatch, edited) -> None:
    import inspect

    assert policy._code_version() == policy.CODE_VERSION
    source = inspect.getsource
    monkeypatch.setattr(
        inspect, "getsource", lambda m: source(m) + ("\n# edited" if m.__name__ == edited else "")
    )
    assert policy._code_version() != policy.CODE_VERSION


def test_save_load_round_trip_and_seeded_determinism(tmp_path) -> None:
    train, val = normalised_sets(3, 2)
    model = tiny_model().fit(train, val, np.random.default_rng(3))
    again = tiny_model().fit(train, val, np.random.default_rng(3))
    w1, w2 = weights(model), weights(again)
    assert all(torch.equal(w1[k], w2[k]) for k in w1)
    model.save(tmp_path / "m")
    loaded = TPTransformer.load(tmp_path / "m")
    world = val.to_world().without_trajectories()
    a, b = model.predict(world), loaded.predict(world)
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert len(a) == int(val.index["n_steps"].sum())
    assert np.allclose(np.linalg.norm(a[["qx", "qy", "qz", "qw"]].to_numpy(), axis=1), 1.0)
    # world units out: compare with the world ground truth's scale
    truth = val.to_world().trajectories
    assert truth is not None and abs(a["x"].mean() - truth["x"].mean()) < 300


def test_unknown_object_type_is_a_clear_error() -> None:
    train, val = normalised_sets(2, 1)
    model = tiny_model(max_epochs=1).fit(train, val, np.random.default_rng(0))
    scenes = val.scenes.copy()
    scenes.loc[0, "object_type"] = "kettle"
    with pytest.raises(ValueError, match="kettle"):
        model.predict(DemoSet(val.index, scenes, None, val.stats))


# --- the array fast path ---------------------------------------------------------------------


@pytest.mark.parametrize("stride", [1, 2])
def test_array_fast_path_matches_predict_and_the_full_forward(stride: int) -> None:
    train, val = normalised_sets(3, 2)
    model = tiny_model(causal=True, decoder_stride=stride).fit(train, val, np.random.default_rng(4))
    world = val.to_world().without_trajectories()
    tables = model.predict(world)
    for task, group in world.index.groupby("task"):
        ids = list(group["demo_id"])
        scenes = [world.scenes[world.scenes["demo_id"] == d] for d in ids]
        poses = np.stack([s[POSE].to_numpy(np.float64) for s in scenes])  # (N, O, 7)
        types = list(scenes[0]["object_type"])
        steps = int(group["n_steps"].iloc[0])
        batch = model.predict_arrays(poses, types, str(task), steps)
        assert batch.shape == (len(ids), steps, 7)
        for i, d in enumerate(ids):
            expected = tables[tables["demo_id"] == d].sort_values("step")[POSE].to_numpy()
            assert np.abs(batch[i] - expected).max() < 1e-4  # mm
            single = model.predict_arrays(poses[i], types, str(task))  # the task's length
            assert np.abs(single - batch[i]).max() < 1e-4
        # object order is free in the fast path too
        flipped = model.predict_arrays(poses[:, ::-1], types[::-1], str(task), steps)
        assert np.abs(flipped - batch).max() < 1e-3
        # bfloat16 stays close (relative to the workspace scale)
        bf16 = model.predict_arrays(poses, types, str(task), steps, precision="bfloat16")
        assert model.stats_ is not None
        assert np.abs(bf16[..., :3] - batch[..., :3]).max() < 0.05 * model.stats_.scale
    # the cached first decoder block gives what the network's own forward gives
    b = encode(val, model.vocab_)
    with torch.inference_mode():
        full = model.net_(b.objects, b.object_mask, b.queries, b.step_mask).double().numpy()
    fast = model._infer(b.objects, b.object_mask, b.task_cols.numpy(), b.step_mask.sum(1).numpy())
    mask = b.step_mask.numpy()
    assert np.abs(fast[mask] - full[mask]).max() < 1e-5
    assert np.all(fast[~mask] == 0.0)


def test_array_fast_path_rejects_bad_input_by_name() -> None:
    train, val = normalised_sets(2, 1)
    model = tiny_model(max_epochs=1).fit(train, val, np.random.default_rng(0))
    world = val.to_world()
    first = world.index.iloc[0]
    scene = world.scenes[world.scenes["demo_id"] == first["demo_id"]]
    poses, types, task = scene[POSE].to_numpy(np.float64), list(scene["object_type"]), first["task"]
    with pytest.raises(ValueError, match=r"poses: expected shape \(N, 2, 7\)"):
        model.predict_arrays(poses[:, :3], types, task)
    with pytest.raises(ValueError, match=r"object_types\[1\].*kettle"):
        model.predict_arrays(poses, [types[0], "kettle"], task)
    with pytest.raises(ValueError, match=r"task.*juggle"):
        model.predict_arrays(poses, types, "juggle")
    with pytest.raises(ValueError, match="poses: expected finite"):
        model.predict_arrays(np.where(np.eye(2, 7, dtype=bool), np.nan, poses), types, task)
    with pytest.raises(ValueError, match="n_steps: expected ≥ 1"):
        model.predict_arrays(poses, types, task, n_steps=0)
    with pytest.raises(ValueError, match="precision"):
        model.predict_arrays(poses, types, task, precision="float16")  # type: ignore[arg-type]


def test_offset_from_mean_starts_at_the_training_mean_and_round_trips(tmp_path) -> None:
    train, val = normalised_sets(3, 2)
    # lr ≈ 0: the zero-initialised head leaves the prior alone
    model = tiny_model(output="offset_from_mean", max_epochs=1, lr=1e-12, warmup_epochs=0)
    model.fit(train, val, np.random.default_rng(1))
    assert train.trajectories is not None and model.prior_ is not None
    rows = train.trajectories.merge(train.index[["demo_id", "task"]], on="demo_id")
    mean = rows.groupby(["task", "step"])[["x", "y", "z"]].mean()
    pred = model.predict(val.without_trajectories()).merge(
        val.index[["demo_id", "task"]], on="demo_id"
    )
    expected = mean.loc[list(zip(pred["task"], pred["step"], strict=True))].to_numpy()
    assert np.abs(pred[["x", "y", "z"]].to_numpy() - expected).max() < 1e-5
    # a request longer than any training demo holds the task's last mean pose
    first = val.to_world().index.iloc[0]
    scene = val.to_world().scenes
    scene = scene[scene["demo_id"] == first["demo_id"]]
    long = model.predict_arrays(
        scene[POSE].to_numpy(), list(scene["object_type"]), first["task"], 2 * first["n_steps"]
    )
    assert np.abs(long[-1] - long[first["n_steps"]]).max() < 1e-4
    model.save(tmp_path / "m")
    loaded = TPTransformer.load(tmp_path / "m")
    assert loaded.prior_ is not None and torch.equal(loaded.prior_, model.prior_)
    pd.testing.assert_frame_equal(
        model.predict(val.without_trajectories()), loaded.predict(val.without_trajectories())
    )


def test_a_large_batch_accumulated_in_parts_gives_the_same_update(monkeypatch) -> None:
    train, val = normalised_sets(4, 1)
    whole = tiny_model(batch_size=None, max_epochs=1).fit(train, val, np.random.default_rng(2))
    monkeypatch.setattr(policy, "MICRO_BATCH", 3)  # 8 demos -> parts of 3, 3, 2
    parts = tiny_model(batch_size=None, max_epochs=1).fit(train, val, np.random.default_rng(2))
    w1, w2 = weights(whole), weights(parts)
    assert all(torch.allclose(w1[k], w2[k], atol=1e-5) for k in w1)
    assert whole.history_[-1]["train_loss"] == pytest.approx(parts.history_[-1]["train_loss"])


def test_rotation_matrix_tokens_do_not_see_the_quaternion_sign(tmp_path) -> None:
    train, val = normalised_sets(3, 2)
    model = tiny_model(object_rotation="matrix", max_epochs=2).fit(
        train, val, np.random.default_rng(0)
    )
    vocab = model.vocab_
    assert vocab.token_width == 7 + len(vocab.object_types) + len(vocab.tasks) + 9
    flipped = val.scenes.copy()
    flipped[["qx", "qy", "qz", "qw"]] *= -1.0  # the same rotations
    a, b = encode(val, vocab), encode(DemoSet(val.index, flipped, None, val.stats), vocab)
    assert torch.equal(a.objects, b.objects)
    real = a.object_mask
    assert torch.all(a.objects[..., 3:7][real] == 0)  # the quaternion slot is unused
    rot = a.objects[..., vocab.first_rotation_column :][real].reshape(-1, 3, 3).double()
    assert torch.allclose(rot @ rot.transpose(1, 2), torch.eye(3, dtype=torch.float64), atol=1e-6)
    # a quaternion token, by contrast, changes with the sign
    plain = tiny_model(max_epochs=1).fit(train, None, np.random.default_rng(0)).vocab_
    assert not torch.equal(
        encode(val, plain).objects,
        encode(DemoSet(val.index, flipped, None, val.stats), plain).objects,
    )
    # unknown orientations enter as a zero matrix
    hidden = val.scenes.copy()
    hidden["has_orientation"] = False
    c = encode(DemoSet(val.index, hidden, None, val.stats), vocab)
    assert torch.all(c.objects[..., vocab.first_rotation_column :] == 0)
    model.save(tmp_path / "m")
    loaded = TPTransformer.load(tmp_path / "m")
    assert loaded.vocab_ == vocab
    pd.testing.assert_frame_equal(
        loaded.predict(val.without_trajectories()), model.predict(val.without_trajectories())
    )


def test_a_vocabulary_saved_with_the_earlier_rotation_flags_loads_as_it_was_trained() -> None:
    vocab = Vocabulary.from_data(["cup"], ["pick"], 10, 12.5)
    saved = vocab.to_json()
    assert saved.pop("object_rotation") == "quaternion"
    # before the option (no key), then with its two flags
    for flags, expected in (
        ({}, "quaternion"),
        ({"rotation_matrix": True, "positive_w": False}, "matrix"),
        ({"rotation_matrix": False, "positive_w": True}, "quaternion_positive_w"),
    ):
        loaded = Vocabulary.from_json({**saved, **flags})
        assert loaded == replace(vocab, object_rotation=expected)
        assert loaded.rotation_matrix == (expected == "matrix")
    with pytest.raises(ValueError, match=r"object_rotation: expected one of .*got 'euler'"):
        Vocabulary.from_json({**saved, "object_rotation": "euler"})


def test_positive_w_tokens_give_q_and_minus_q_one_token() -> None:
    train, val = normalised_sets(3, 2)
    vocab = replace(vocabulary_of(train), object_rotation="quaternion_positive_w")
    flipped = val.scenes.copy()
    flipped[["qx", "qy", "qz", "qw"]] *= -1.0  # the same rotations
    a, b = encode(val, vocab), encode(DemoSet(val.index, flipped, None, val.stats), vocab)
    assert torch.equal(a.objects, b.objects)
    assert torch.all(a.objects[..., 6][a.object_mask] >= 0)  # qw
    plain = vocabulary_of(train)
    assert vocab.token_width == plain.token_width  # the quaternion slot, no extra columns
    as_recorded = encode(DemoSet(val.index, flipped, None, val.stats), plain).objects
    assert not torch.equal(encode(val, plain).objects, as_recorded)


def test_aligned_tokens_sign_each_quaternion_toward_its_reference_and_copies_as_their_demo(
    tmp_path,
) -> None:
    train, val = normalised_sets(3, 2)
    vocab = vocabulary_of(train, "quaternion_aligned")
    # one reference per (task, object type) of the recorded scenes, and no extra columns
    scenes = train.scenes.merge(train.index[["demo_id", "task"]], on="demo_id")
    pairs = {(str(t), str(o)) for t, o in zip(scenes["task"], scenes["object_type"], strict=True)}
    assert {(t, o) for t, o, _ in vocab.rotation_reference} == pairs
    assert vocab.token_width == vocabulary_of(train).token_width
    # q and −q (one rotation) give one token, on the reference's side
    flipped = val.scenes.copy()
    flipped[QUAT] *= np.where(np.arange(len(flipped)) % 2 == 0, -1.0, 1.0)[:, None]
    a, b = encode(val, vocab), encode(DemoSet(val.index, flipped, None, val.stats), vocab)
    assert torch.equal(a.objects, b.objects)
    tasks = np.array(val.index["task"])
    types = np.array(vocab.object_types)[a.objects[..., 7 : vocab.first_task_column].argmax(-1)]
    for i, j in zip(*np.nonzero(a.object_mask.numpy()), strict=True):
        ref = np.array(vocab.reference_of(str(tasks[i]), str(types[i, j])))
        assert float(a.objects[i, j, 3:7].double().numpy() @ ref) >= 0.0
    # a rotated copy keeps its recorded demo's sign, even where its own would be the other one:
    # its token is the demo's aligned token turned, continuous in the turn's angle
    demo = train.index.iloc[0]
    scene = train.scenes[train.scenes["demo_id"] == demo["demo_id"]]
    turns = quat_about_axis(UP, np.deg2rad(np.arange(-180, 181, 30)))
    copies = [f"{demo['demo_id']}~aug{k:02d}" for k in range(len(turns))]
    copy_scenes = []
    for cid, turn in zip(copies, turns, strict=True):
        turned = scene.assign(demo_id=cid)
        turned[QUAT] = quat_multiply(turn, scene[QUAT].to_numpy())
        copy_scenes.append(turned)
    augmented = replace(
        train,
        index=pd.concat(
            [train.index]
            + [train.index.iloc[[0]].assign(demo_id=c, source="augment") for c in copies],
            ignore_index=True,
        ),
        scenes=pd.concat([train.scenes, *copy_scenes], ignore_index=True),
        trajectories=None,
    )
    tokens = encode(augmented, vocab).objects
    recorded = tokens[0, : len(scene), 3:7].double().numpy()
    ref = np.array([vocab.reference_of(str(demo["task"]), str(o)) for o in scene["object_type"]])
    own_side_differs = False
    for k, turn in enumerate(turns):
        copy = tokens[len(train) + k, : len(scene), 3:7].double().numpy()
        assert np.allclose(copy, quat_multiply(turn, recorded), atol=1e-6)
        own_side_differs |= bool(np.any(np.sum(copy * ref, axis=1) < 0))
    assert own_side_differs  # the test would pass vacuously otherwise
    # saved and loaded with the model; the array fast path aligns as encode does
    model = tiny_model(max_epochs=1, object_rotation="quaternion_aligned")
    model.fit(train, val, np.random.default_rng(0))
    model.save(tmp_path / "m")
    loaded = TPTransformer.load(tmp_path / "m")
    assert loaded.vocab_ == model.vocab_ and loaded.vocab_.rotation_reference
    world = val.to_world()
    first = world.index.iloc[0]
    objects = world.scenes[world.scenes["demo_id"] == first["demo_id"]]
    poses = objects[POSE].to_numpy(np.float64)
    negated = poses.copy()
    negated[:, 3:] *= -1.0
    kinds, task = list(objects["object_type"]), str(first["task"])
    assert np.array_equal(
        loaded.predict_arrays(poses, kinds, task), loaded.predict_arrays(negated, kinds, task)
    )


def test_hull_projection_predicts_inside_the_recorded_demos_hull(tmp_path) -> None:
    train, val = normalised_sets(4, 2)
    assert train.trajectories is not None
    # an augmented copy far from its demo: the hull is spanned by the recorded demos only
    first = train.index.iloc[0]
    copy_id = f"{first['demo_id']}~aug0"
    index = pd.concat(
        [train.index, train.index.iloc[[0]].assign(demo_id=copy_id, source="augment")],
        ignore_index=True,
    )
    moved = train.trajectories[train.trajectories["demo_id"] == first["demo_id"]].copy()
    moved["demo_id"], moved["x"] = copy_id, moved["x"] + 5.0
    shown = train.scenes[train.scenes["demo_id"] == first["demo_id"]].assign(demo_id=copy_id)
    augmented = replace(
        train,
        index=index,
        scenes=pd.concat([train.scenes, shown], ignore_index=True),
        trajectories=pd.concat([train.trajectories, moved], ignore_index=True),
    )
    hull = {"position_residual": 0.0, "orientation_residual": 0.0}
    run = tmp_path / "run"
    plain = tiny_model().fit(augmented, val, np.random.default_rng(5), FitContext(run_dir=run))
    model = tiny_model(hull_projection=hull)
    epochs: list[int] = []
    model.fit(
        augmented,
        val,
        np.random.default_rng(5),
        FitContext(run_dir=run, on_epoch_end=epochs.append),
    )
    assert epochs == []  # the projection changes inference only: the finished run is reused
    w_plain, w_hull = weights(plain), weights(model)
    assert all(torch.equal(w_plain[k], w_hull[k]) for k in w_plain)
    request = val.without_trajectories()
    pred = model.predict(request).merge(val.index[["demo_id", "task"]], on="demo_id")
    raw = plain.predict(request)
    rows = train.trajectories.merge(train.index[["demo_id", "task"]], on="demo_id")
    for task, got in pred.groupby("task"):
        demos = rows[rows["task"] == task].sort_values(["demo_id", "step"])
        span = np.stack(
            [g[["x", "y", "z"]].to_numpy().ravel() for _, g in demos.groupby("demo_id")]
        )
        centre = span.mean(0)
        for _, one in got.groupby("demo_id"):
            offset = one.sort_values("step")[["x", "y", "z"]].to_numpy().ravel() - centre
            weights_ = np.linalg.lstsq((span - centre).T, offset, rcond=None)[0]
            assert np.abs((span - centre).T @ weights_ - offset).max() < 1e-5
    assert np.abs(pred[["x", "y", "z"]].to_numpy() - raw[["x", "y", "z"]].to_numpy()).max() > 1e-3
    np.testing.assert_allclose(np.linalg.norm(pred[["qx", "qy", "qz", "qw"]], axis=1), 1.0)
    model.save(tmp_path / "m")
    loaded = TPTransformer.load(tmp_path / "m")
    pd.testing.assert_frame_equal(model.predict(request), loaded.predict(request), check_exact=True)
    (tmp_path / "m" / "weights.safetensors").unlink()
    plain.save(tmp_path / "plain")
    (tmp_path / "plain" / "weights.safetensors").rename(tmp_path / "m" / "weights.safetensors")
    with pytest.raises(ValueError, match="the config has hull_projection, expected the arrays"):
        TPTransformer.load(tmp_path / "m")


def val_ade_mm(pred: pd.DataFrame, val: DemoSet) -> float:
    """Mean over `val`'s demos of the mean step position error, in mm (the training log's)."""
    assert val.trajectories is not None and val.stats is not None
    both = pred.merge(val.trajectories, on=["demo_id", "step"], suffixes=("", "_true"))
    err = np.linalg.norm(
        both[["x", "y", "z"]].to_numpy() - both[["x_true", "y_true", "z_true"]].to_numpy(), axis=1
    )
    return float(pd.Series(err).groupby(both["demo_id"]).mean().mean() * val.stats.scale)


def best_val_ade_mm(model: TPTransformer) -> float:
    scores = [v for row in model.history_ if isinstance(v := row["val_ade_mm"], float)]
    assert len(scores) == len(model.history_)  # every epoch was scored on validation
    return min(scores)


def test_select_epoch_chooses_the_epoch_on_the_projected_validation_prediction(tmp_path) -> None:
    train, val = normalised_sets(4, 2)
    request, run = val.without_trajectories(), tmp_path / "run"
    inference_only = {"position_residual": 0.0, "orientation_residual": 0.0}
    plain = tiny_model(max_epochs=4, hull_projection=inference_only)
    plain.fit(train, val, np.random.default_rng(5), FitContext(run_dir=run))
    # without select_epoch the log scores the network's own prediction, not the projected one
    best = best_val_ade_mm(plain)
    raw = tiny_model(max_epochs=4).fit(
        train, val, np.random.default_rng(5), FitContext(run_dir=run)
    )
    assert val_ade_mm(raw.predict(request), val) == pytest.approx(best, rel=1e-4)
    assert abs(val_ade_mm(plain.predict(request), val) - best) > 1e-2 * best
    epochs: list[int] = []
    model = tiny_model(max_epochs=4, hull_projection={**inference_only, "select_epoch": True})
    model.fit(
        train, val, np.random.default_rng(5), FitContext(run_dir=run, on_epoch_end=epochs.append)
    )
    assert epochs == [1, 2, 3, 4]  # the projection is part of this training: not reused
    best = best_val_ade_mm(model)
    assert val_ade_mm(model.predict(request), val) == pytest.approx(best, rel=1e-4)


def test_average_best_epochs_keeps_the_mean_of_the_k_best_epochs_weights(tmp_path) -> None:
    from safetensors.torch import load_file

    train, val = normalised_sets(3, 2)
    n, k = 6, 3
    per_epoch: list[dict[str, torch.Tensor]] = []

    def record(run: Path) -> Callable[[int], None]:
        # the checkpoint written every epoch holds that epoch's weights
        def read(epoch: int) -> None:
            tensors = load_file(str(run / "last.safetensors"))
            per_epoch.append({a[6:]: v for a, v in tensors.items() if a.startswith("model.")})

        return read

    config = {"max_epochs": n, "patience": 100, "checkpoint_every": 1, "lr_schedule": "constant"}
    averaged = tiny_model(**config, average_best_epochs=k)
    averaged.fit(
        train,
        val,
        np.random.default_rng(3),
        FitContext(run_dir=tmp_path / "k", on_epoch_end=record(tmp_path / "k")),
    )
    scores = np.array([row["val_ade_mm"] for row in averaged.history_], dtype=float)
    assert len(per_epoch) == n and len(set(scores.tolist())) == n  # no ties to break
    best = np.argsort(scores, kind="stable")[:k]
    w = weights(averaged)
    for name, value in w.items():
        expected = torch.stack([per_epoch[e][name] for e in best]).mean(0)
        assert torch.allclose(value, expected, rtol=0, atol=1e-7), name
    assert not torch.equal(w["head.weight"], per_epoch[best[0]]["head.weight"])
    # k = 1 is the best epoch's weights, and averaging leaves the training itself alone
    single = tiny_model(**config).fit(train, val, np.random.default_rng(3))
    assert [row["val_ade_mm"] for row in single.history_] == scores.tolist()
    assert all(torch.equal(v, per_epoch[best[0]][name]) for name, v in weights(single).items())
    with pytest.raises(ValidationError, match="average_best_epochs"):
        tiny_model(average_best_epochs=0)


# --- hidden orientations ----------------------------------------------------------------------


def test_hidden_orientation_types_enter_as_unknown_orientations(tmp_path) -> None:
    train, val = normalised_sets(3, 2)
    model = tiny_model(max_epochs=1, hidden_orientation_types=["cup"])
    model.fit(train, val, np.random.default_rng(0))
    vocab = model.vocab_
    assert vocab.hidden_orientation_types == ("cup",)
    # the same tokens as scenes whose cups have no recorded orientation
    unknown = val.scenes.copy()
    unknown.loc[unknown["object_type"] == "cup", "has_orientation"] = False
    seen_all = replace(vocab, hidden_orientation_types=())
    hidden = encode(val, vocab).objects
    assert torch.equal(
        hidden, encode(DemoSet(val.index, unknown, None, val.stats), seen_all).objects
    )
    # only the cups' quaternion slots are zero: the other objects keep theirs
    cup = hidden[..., 7 + vocab.object_types.index("cup")] == 1
    block = hidden[..., 7 + vocab.object_types.index("block")] == 1
    assert torch.all(hidden[..., 3:7][cup] == 0)
    assert torch.all(hidden[..., 3:7][block].abs().sum(-1) > 0.5)
    # the array fast path hides them too, and the saved model keeps the option
    world = val.to_world().without_trajectories()
    ids = list(world.index.loc[world.index["task"] == "pick", "demo_id"])
    scenes = [world.scenes[world.scenes["demo_id"] == d] for d in ids]
    poses = np.stack([s[POSE].to_numpy(np.float64) for s in scenes])
    types = list(scenes[0]["object_type"])
    turned = poses.copy()
    turned[:, types.index("cup"), 3:] = [0.0, 0.0, 0.0, 1.0]  # another cup orientation
    np.testing.assert_array_equal(
        model.predict_arrays(poses, types, "pick"), model.predict_arrays(turned, types, "pick")
    )
    model.save(tmp_path / "m")
    assert TPTransformer.load(tmp_path / "m").vocab_ == vocab
    with pytest.raises(
        ValueError, match=r"hidden_orientation_types: expected object types .*'mug'"
    ):
        tiny_model(max_epochs=1, hidden_orientation_types=["mug"]).fit(
            train, val, np.random.default_rng(0)
        )
