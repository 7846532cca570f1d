"""Distilled training targets (tptraj/models/distill.py): a cross-fitted ridge_select teacher,
moved with each rotated copy, and the TP-Transformer training on them (`distill`)."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
import torch
from pydantic import ValidationError

from schemas.params.prep import AugmentParams
from schemas.params.transformer import TransformerParams
from tests.conftest import make_tiny_lab
from tests.test_transformer import TINY
from tptraj.data import DemoSet
from tptraj.geometry import quat_about_axis, quat_rotate
from tptraj.models.distill import distilled
from tptraj.models.transformer import TPTransformer
from tptraj.models.transformer.policy import encode, mean_prior
from tptraj.prep.augment import augment_demos
from tptraj.prep.normalise import fit_stats

XYZ = ["x", "y", "z"]
UP = np.array([0.0, 1.0, 0.0])


def push_sets(noise_mm: float) -> tuple[DemoSet, DemoSet, DemoSet]:
    """make_tiny_lab's position-only `push` task (the path is linear in the puck's position,
    plus noise_mm per step): (train, val) normalised with the noisy train's stats, and the
    same train demos without noise (the same draws), in the same units."""
    noisy, clean = (make_tiny_lab(3, 40, noise_mm=n).task("push") for n in (noise_mm, 0.0))
    stats = fit_stats(noisy.split("train").trajectories)
    return (
        noisy.split("train").to_normalised(stats),
        noisy.split("val").to_normalised(stats),
        clean.split("train").to_normalised(stats),
    )


def positions(demos: DemoSet, demo: str) -> np.ndarray:
    """The demo's path (T, 3) by step."""
    assert demos.trajectories is not None
    rows = demos.trajectories[demos.trajectories["demo_id"] == demo]
    return rows.sort_values("step")[XYZ].to_numpy(np.float64)


def test_the_cross_fitted_teacher_keeps_what_the_scene_explains_and_not_the_demo_noise() -> None:
    train, val, clean = push_sets(noise_mm=5.0)
    taught = distilled(train, val, 1.0)
    half = distilled(train, val, 0.5)

    def error(demos: DemoSet) -> float:  # mean distance to the noise-free paths
        return float(
            np.mean(
                [
                    np.linalg.norm(positions(demos, d) - positions(clean, d), axis=1).mean()
                    for d in demos.demo_ids
                ]
            )
        )

    # 24 demos, a path linear in 3 features: the ridge left without the demo errs by about
    # sqrt(4/23) of the noise, and never sees the demo's own noise (in-sample it would carry
    # some 4/24 of it back)
    assert error(taught) < 0.5 * error(train)
    for d in train.demo_ids:
        np.testing.assert_allclose(
            positions(half, d), 0.5 * (positions(train, d) + positions(taught, d)), atol=1e-12
        )
    # the teacher of a demo does not move with the demo's own path (the cross-fitting); without
    # validation demos the objects and λ are fixed, so nothing else moves it either
    assert train.trajectories is not None
    first, second = train.demo_ids[:2]
    shifted = train.trajectories.copy()
    shifted.loc[shifted["demo_id"] == first, "x"] += 3.0
    before = distilled(train, None, 1.0)
    after = distilled(replace(train, trajectories=shifted), None, 1.0)
    np.testing.assert_allclose(positions(after, first), positions(before, first), atol=1e-12)
    assert np.abs(positions(after, second) - positions(before, second)).max() > 1e-3


def test_a_rotated_copy_gets_its_demo_teacher_moved_by_the_copy_rotation() -> None:
    train, val, _ = push_sets(noise_mm=2.0)
    # every copy turned by 90° about the vertical through its step-0 position; the push path
    # is a straight line, so only the puck fixes the rotation about it
    params = AugmentParams(copies=2, angle_min_deg=90.0, angle_max_deg=90.0 + 1e-7, pivot="start")
    augmented = augment_demos(train, params, "y", np.random.default_rng(0))
    taught, recorded = distilled(augmented, val, 1.0), distilled(train, val, 1.0)
    assert taught.scenes.equals(augmented.scenes) and taught.index.equals(augmented.index)
    assert taught.trajectories is not None and augmented.trajectories is not None
    np.testing.assert_array_equal(
        taught.trajectories[["demo_id", "step", "qx", "qy", "qz", "qw"]].to_numpy(),
        augmented.trajectories[["demo_id", "step", "qx", "qy", "qz", "qw"]].to_numpy(),
    )
    turn = quat_about_axis(UP, np.pi / 2)
    copies = augmented.index[augmented.index["source"] == "augment"]
    assert len(copies) == 2 * len(train)
    for copy, demo in zip(copies["demo_id"], copies["source_demo"], strict=True):
        pivot = positions(train, demo)[0]
        expected = quat_rotate(turn, positions(recorded, demo) - pivot) + pivot
        np.testing.assert_allclose(positions(taught, copy), expected, atol=1e-6)


def test_non_rigid_copies_fail_clearly_and_a_lone_demo_keeps_its_targets() -> None:
    train, val, _ = push_sets(noise_mm=2.0)
    rng = np.random.default_rng(0)
    blended = AugmentParams(copies=1, angle_min_deg=30.0, angle_max_deg=60.0, start_blend=0.5)
    augmented = augment_demos(train, blended, "y", np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"~aug0' is not a rigid motion of its source"):
        distilled(augmented, val, 0.5)
    # K = 1, 2: a demo's teacher would be fitted on at most one other demo, whose path it
    # would be whatever the scene; the demos and their copies keep their targets
    for k in (1, 2):
        few = augment_demos(train.select(train.demo_ids[:k]), AugmentParams(copies=2), "y", rng)
        with pytest.warns(UserWarning, match=f"'push' has {k} recorded train demo.*at least 3"):
            kept = distilled(few, val, 0.5)
        assert kept.trajectories is not None and few.trajectories is not None
        pd.testing.assert_frame_equal(kept.trajectories, few.trajectories, check_exact=True)
    with warnings.catch_warnings():  # K = 3: a teacher (the first test checks its paths)
        warnings.simplefilter("error")
        three = train.select(train.demo_ids[:3])
        taught = distilled(three, val, 0.5).trajectories
    assert taught is not None and three.trajectories is not None
    assert not np.allclose(taught[XYZ], three.trajectories[XYZ])
    orphan = replace(train, index=train.index.assign(source_demo="gone"))
    with pytest.raises(ValueError, match="source_demo 'gone', which is not a recorded demo"):
        distilled(orphan, val, 0.5)
    with pytest.raises(ValidationError, match="weight"):
        TransformerParams.model_validate({"distill": {"weight": 0.0}})


def test_a_distilled_transformer_trains_on_the_distilled_targets() -> None:
    train, val, _ = push_sets(noise_mm=5.0)
    config = {**TINY, "max_epochs": 1, "output": "offset_from_mean"}
    plain = TPTransformer(TransformerParams.model_validate(config))
    plain.fit(train, val, np.random.default_rng(0))
    model = TPTransformer(TransformerParams.model_validate({**config, "distill": {"weight": 1.0}}))
    model.fit(train, val, np.random.default_rng(0))
    assert model.prior_ is not None and plain.prior_ is not None
    # offset_from_mean starts from the mean of the targets it trains on
    expected = mean_prior(encode(distilled(train, val, 1.0), model.vocab_), model.vocab_)
    torch.testing.assert_close(model.prior_, expected, rtol=0, atol=0)
    assert (model.prior_ - plain.prior_).abs().max() > 1e-3
