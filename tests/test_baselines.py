"""TP-GMM, KMP, TP-ProMP and the reference baselines against hand-computed or known truth."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from schemas.params.baselines import (
    FrameMeanConfig,
    KMPConfig,
    RidgeConfig,
    TPGMMConfig,
    TPProMPConfig,
)
from tests.conftest import make_tiny_lab, normalised_splits, scene_row
from tptraj.data import DemoSet, trajectories_frame
from tptraj.geometry import (
    matrix_to_quat,
    quat_about_axis,
    quat_multiply,
    quat_rotate,
    quat_to_matrix,
)
from tptraj.models.frames import (
    FrameSpec,
    frame_names,
    frame_transforms,
    poses_to_local,
    task_n_steps,
)
from tptraj.models.gaussian import fit_tp_gmm, gaussian_product, gmr
from tptraj.models.kmp import KMPModel, kmp_predict
from tptraj.models.reference import (
    FrameMeanBaseline,
    MeanBaseline,
    RidgeBaseline,
    RidgeSelectBaseline,
    select_forward,
)
from tptraj.models.tpgmm import TPGMMModel, frame_data
from tptraj.models.tppromp import TPProMPModel, basis, fit_promp, promp_steps
from tptraj.prep.normalise import NormStats

IDENTITY = NormStats(mean=(0.0, 0.0, 0.0), scale=1.0)


@pytest.fixture(scope="module")
def lab():
    world = make_tiny_lab(seed=1, n_demos=20)
    return world, normalised_splits(world)


def ade_mm(model, test: DemoSet, world: DemoSet) -> float:
    pred = model.predict(test.to_world())
    truth = world.select(test.demo_ids).trajectories
    assert truth is not None
    return float(
        np.mean(
            np.linalg.norm(
                pred[["x", "y", "z"]].to_numpy() - truth[["x", "y", "z"]].to_numpy(), axis=1
            )
        )
    )


# --- TP-GMM ---------------------------------------------------------------------------------


def test_tpgmm_one_frame_one_component_is_the_gaussian_conditional(lab) -> None:
    _, (train, _, test) = lab
    push = train.task("push")
    cfg = TPGMMConfig(object_frames=False, global_frame=True, n_components=1, reg=1e-3)
    model = TPGMMModel(cfg).fit(push, None, np.random.default_rng(0))
    pred = model.predict(test.task("push"))

    poses = push.trajectory_array()[..., :3]  # (N, T, 3) normalised, world frame
    n, steps, _ = poses.shape
    s = np.linspace(0, 1, steps)
    data = np.concatenate([np.tile(s, n)[:, None], poses.reshape(-1, 3)], axis=1)  # (N·T, 4)
    mu = data.mean(axis=0)
    cov = ((data - mu).T @ (data - mu) + 1e-3 * np.eye(4)) / len(data)
    expected = mu[1:] + np.outer(s - mu[0], cov[1:, 0] / cov[0, 0])  # (T, 3)
    for _, g in pred.groupby("demo_id"):
        np.testing.assert_allclose(g[["x", "y", "z"]].to_numpy(), expected, atol=1e-9)


@pytest.mark.parametrize("k", [2, 4, 7])
def test_em_objective_never_decreases(lab, k: int) -> None:
    _, (train, _, _) = lab
    reach = train.task("reach")
    rot, origin = frame_transforms(reach.scenes, reach.demo_ids, ["cup1", "box1", "world"], "y")
    local = poses_to_local(reach.trajectory_array(), rot, origin)
    model = fit_tp_gmm(frame_data(local, np.linspace(0, 1, local.shape[2])), k, 1e-3, 60, tol=0)
    assert 2 <= len(model.objective) <= 60
    assert np.all(np.diff(model.objective) >= -1e-8 * np.abs(model.objective[1:]))
    assert np.isclose(model.priors.sum(), 1.0)


def test_gmr_and_product_by_hand() -> None:
    # one component: GMR = conditional; product of N(0, 1) and N(2, 1) = N(1, 1/2)
    mean, cov = gmr(
        np.array([1.0]),
        np.array([[0.5, 1.0]]),
        np.array([[[2.0, 1.0], [1.0, 3.0]]]),
        np.array([1.5]),
    )
    np.testing.assert_allclose(mean, [[1.0 + 0.5 * 1.0]])
    np.testing.assert_allclose(cov, [[[3.0 - 0.5]]])
    m, c = gaussian_product(np.array([[0.0], [2.0]]), np.array([[[1.0]], [[1.0]]]))
    np.testing.assert_allclose(m, [1.0])
    np.testing.assert_allclose(c, [[0.5]])


# --- invariance of every task-parameterised model -------------------------------------------


def _rigid(demos: DemoSet, q: np.ndarray, t: np.ndarray) -> DemoSet:
    """The same rigid motion (rotation q about the origin, then translation t) applied to
    scenes and trajectories."""

    def move(df: pd.DataFrame) -> pd.DataFrame:
        out = df.copy()
        p = df[["x", "y", "z"]].to_numpy()
        out[["x", "y", "z"]] = quat_rotate(np.broadcast_to(q, (len(p), 4)), p) + t
        out[["qx", "qy", "qz", "qw"]] = quat_multiply(q, df[["qx", "qy", "qz", "qw"]].to_numpy())
        return out

    return replace(
        demos,
        scenes=move(demos.scenes),
        trajectories=None if demos.trajectories is None else move(demos.trajectories),
    )


INVARIANT = [
    TPGMMModel(TPGMMConfig(global_frame=False, n_components=3)),
    KMPModel(KMPConfig(global_frame=False, n_components=3)),
    TPProMPModel(TPProMPConfig(global_frame=False, n_rbf=6)),
    FrameMeanBaseline(FrameMeanConfig(global_frame=False)),
]


@pytest.mark.parametrize("model", INVARIANT, ids=lambda m: m.name)
def test_prediction_moves_with_the_scene(lab, model) -> None:
    _, (train, val, test) = lab
    reach = test.task("reach")
    model.fit(train.task("reach"), val.task("reach"), np.random.default_rng(0))
    q = quat_about_axis(np.array([0.0, 1.0, 0.0]), 0.7)  # about the vertical (paired frames)
    t = np.array([0.4, 0.1, -0.3])
    moved_pred = model.predict(_rigid(reach, q, t))
    expected = _rigid(DemoSet(reach.index, reach.scenes, model.predict(reach), reach.stats), q, t)
    got, want = moved_pred, expected.trajectories
    assert want is not None
    np.testing.assert_allclose(
        got[["x", "y", "z"]].to_numpy(), want[["x", "y", "z"]].to_numpy(), atol=1e-8
    )
    qa, qb = got[["qx", "qy", "qz", "qw"]].to_numpy(), want[["qx", "qy", "qz", "qw"]].to_numpy()
    np.testing.assert_allclose(np.abs(np.sum(qa * qb, axis=1)), 1.0, atol=1e-8)


# --- KMP -------------------------------------------------------------------------------------


def _reference(n: int = 15) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    s = np.linspace(0, 1, n)
    mean = np.stack([np.sin(3 * s), s**2], axis=1)  # (N, 2)
    cov = np.broadcast_to(0.01 * np.eye(2), (n, 2, 2)).copy()
    return s, mean, cov


def test_kmp_recovers_the_reference_as_lambda_goes_to_zero() -> None:
    s, mean, cov = _reference()
    pred, _ = kmp_predict(s, mean, cov, s, lam=1e-9, lam_c=1.0, width=0.1)
    np.testing.assert_allclose(pred, mean, atol=1e-5)
    loose, _ = kmp_predict(s, mean, cov, s, lam=10.0, lam_c=1.0, width=0.1)
    assert np.max(np.abs(loose - mean)) > 1e-2  # λ really regularises


def test_kmp_mean_passes_through_a_via_point() -> None:
    s, mean, cov = _reference()
    via_s, via = 0.43, np.array([1.5, -0.7])  # far off the reference
    s_all = np.append(s, via_s)
    mean_all = np.vstack([mean, via])
    cov_all = np.concatenate([cov, 1e-8 * np.eye(2)[None]], axis=0)
    query = np.array([via_s, 0.9])
    pred, pred_cov = kmp_predict(s_all, mean_all, cov_all, query, lam=1.0, lam_c=1.0, width=0.1)
    np.testing.assert_allclose(pred[0], via, atol=1e-3)
    assert np.all(np.linalg.eigvalsh(pred_cov) > -1e-9)
    assert np.trace(pred_cov[0]) < np.trace(pred_cov[1])  # certain at the via-point


# --- TP-ProMP --------------------------------------------------------------------------------


def test_promp_recovers_known_weights() -> None:
    rng = np.random.default_rng(0)
    steps, dim = 40, 2
    phi = basis(np.linspace(0, 1, steps), n_rbf=6, rbf_width=1.0, poly_degree=1)
    p = dim * phi.shape[1]
    mean_w = rng.normal(size=p)
    a = rng.normal(size=(p, p)) * 0.05
    cov_w = a @ a.T + 1e-3 * np.eye(p)
    w = rng.multivariate_normal(mean_w, cov_w, size=60)  # (N, p)
    y = np.einsum("tb,ndb->ntd", phi, w.reshape(60, dim, -1)) + 0.01 * rng.normal(
        size=(60, steps, dim)
    )
    model = fit_promp(y, phi, prior_scale=1e-4, prior_dof=2.0, n_iter=50, noise_floor=1e-8)
    se = np.sqrt(np.diag(cov_w) / 60)
    assert np.all(np.abs(model.mean_w - mean_w) < 5 * se + 1e-2)
    assert abs(model.noise - 1e-4) < 3e-5
    mean, cov = promp_steps(model, phi, dim)
    np.testing.assert_allclose(mean, (phi @ model.mean_w.reshape(dim, -1).T))
    assert cov.shape == (steps, dim, dim)


# --- frames ----------------------------------------------------------------------------------


def test_frames_position_only_and_paired(lab) -> None:
    world, _ = lab
    push = world.task("push")
    rot, origin = frame_transforms(push.scenes, push.demo_ids[:2], ["puck1", "world"], "y")
    np.testing.assert_allclose(rot, np.broadcast_to(np.eye(3), rot.shape))  # no invented yaw
    reach = world.task("reach")
    demo = reach.demo_ids[0]
    rot, origin = frame_transforms(reach.scenes, [demo], ["cup1>box1", "box1"], "y")
    sc = reach.scenes[reach.scenes["demo_id"] == demo].set_index("individual")
    cup, box = sc.loc["cup1", ["x", "y", "z"]].to_numpy(float), sc.loc["box1", ["x", "y", "z"]]
    d = box.to_numpy(float) - cup
    d[1] = 0
    np.testing.assert_allclose(rot[0, 0, :, 0], d / np.linalg.norm(d))  # x toward box1
    np.testing.assert_allclose(rot[0, 0, :, 2], [0, 1, 0])  # z up
    np.testing.assert_allclose(origin[0, 0], cup)
    q_box = sc.loc["box1", ["qx", "qy", "qz", "qw"]].to_numpy(float)
    np.testing.assert_allclose(rot[0, 1], quat_to_matrix(q_box), atol=1e-12)
    assert np.abs(np.abs(matrix_to_quat(rot[0, 1]) @ q_box) - 1) < 1e-12
    names = frame_names(reach.scenes, reach.demo_ids, FrameSpec(True, True, True))
    assert names == ["box1", "cup1", "box1>cup1", "cup1>box1", "world"]


def test_task_n_steps_names_the_lengths_as_plain_integers(lab) -> None:
    world, _ = lab
    push = world.task("push")
    assert task_n_steps(push, "push") == int(push.index["n_steps"].iloc[0])
    index = push.index.assign(n_steps=np.where(np.arange(len(push)) == 0, 7, 9))
    mixed = DemoSet(index, push.scenes, None)
    with pytest.raises(ValueError, match=r"task 'push': demos have different n_steps \[7, 9\]"):
        task_n_steps(mixed, "push")
    with pytest.raises(ValueError, match=r"task 'juggle': no demos \(tasks: \['push'\]\)"):
        task_n_steps(mixed, "juggle")


# --- accuracy against the generator's truth ------------------------------------------------


def test_task_parameterised_models_beat_the_mean_baseline(lab) -> None:
    world, (train, val, test) = lab
    rng = np.random.default_rng(0)
    base = ade_mm(MeanBaseline().fit(train, val, rng), test, world)
    for model in (TPGMMModel(), KMPModel(), TPProMPModel(), RidgeBaseline()):
        err = ade_mm(model.fit(train, val, rng), test, world)
        assert err < 0.8 * base, f"{model.name}: {err:.1f} mm vs mean baseline {base:.1f} mm"
    # one frame cannot explain a motion from a fixed home to a moving object: no better than 0.8
    assert ade_mm(FrameMeanBaseline().fit(train, val, rng), test, world) < 1.05 * base


def test_ridge_is_exact_on_linear_scenes(lab) -> None:
    world, (train, val, test) = lab
    model = RidgeBaseline(RidgeConfig(lambdas=[1e-6, 1.0, 1e3])).fit(
        train.task("push"), val.task("push"), np.random.default_rng(0)
    )
    # push is linear in the puck position: only the 1 mm noise remains
    assert ade_mm(model, test.task("push"), world) < 2.5
    assert model.tasks_["push"].pose.lam < 1e3


def test_frame_mean_picks_the_frame_the_motion_lives_in() -> None:
    rng = np.random.default_rng(4)
    up = np.array([0.0, 1.0, 0.0])
    path_local = np.stack([np.linspace(0, 100, 10), np.full(10, 50.0), np.zeros(10)], axis=1)
    index, scenes, trajs = [], [], []
    for i in range(12):
        demo = f"d{i}"
        q = quat_about_axis(up, rng.uniform(-2, 2))
        pos = {"a1": rng.uniform(-300, 300, 3), "b1": rng.uniform(-300, 300, 3)}
        for name, p in pos.items():
            scenes.append(scene_row(demo, name, name[0], p, q, True))
        p = pos["b1"] + quat_rotate(np.broadcast_to(q, (10, 4)), path_local)
        trajs.append(
            trajectories_frame(
                [demo], np.concatenate([p, np.tile([0, 0, 0, 1.0], (10, 1))], axis=1)[None], 12.5
            )
        )
        index.append(
            dict(
                demo_id=demo,
                task="t",
                n_steps=10,
                split="train" if i < 8 else "val",
                source="test",
                source_demo=demo,
                has_orientation=False,
            )
        )
    world = DemoSet(pd.DataFrame(index), pd.DataFrame(scenes), pd.concat(trajs, ignore_index=True))
    train = world.split("train").to_normalised(IDENTITY)
    val = world.split("val").to_normalised(IDENTITY)
    model = FrameMeanBaseline().fit(train, val, np.random.default_rng(0))
    assert model.tasks_["t"].info["frame"] == "b1"
    assert ade_mm(model, val, world) < 1e-6


def with_distractor(demos: DemoSet, rng: np.random.Generator) -> DemoSet:
    """`demos` with one more object per scene, "rock1", at a random place: the motion ignores it."""
    rocks = demos.scenes.groupby("demo_id", sort=False).head(1).copy()
    rocks["individual"], rocks["object_type"] = "rock1", "rock"
    rocks[["x", "y", "z"]] = rng.normal(0.0, 1.0, (len(rocks), 3))
    scenes = pd.concat([demos.scenes, rocks], ignore_index=True)
    return replace(demos, scenes=scenes.sort_values("demo_id", kind="stable"))


def test_ridge_select_leaves_out_an_object_the_motion_ignores(lab) -> None:
    world, (train, val, test) = lab
    rng = np.random.default_rng(7)
    train, val, test = (with_distractor(d.task("push"), rng) for d in (train, val, test))
    config = RidgeConfig(lambdas=[1e-6, 1e-3, 1.0])
    every = RidgeBaseline(config).fit(train, val, np.random.default_rng(0))
    chosen = RidgeSelectBaseline(config).fit(train, val, np.random.default_rng(0))
    assert every.tasks_["push"].objects == ["puck1", "rock1"]
    assert chosen.tasks_["push"].objects == ["puck1"]
    rounds = chosen.tasks_["push"].info["selection"]
    assert [r["added"] for r in rounds] == ["puck1", None]
    # the rock's noise costs the full ridge on 12 demos; the selected one keeps the 1 mm noise
    assert ade_mm(chosen, test, world) < 2.5 < ade_mm(every, test, world)


def test_select_forward_adds_while_the_score_falls() -> None:
    target = {"b", "d"}

    def score(chosen: list[str]) -> float:  # distance to the target set, ties broken by size
        return len(target.symmetric_difference(chosen)) + 0.01 * len(chosen)

    chosen, rounds = select_forward(["a", "b", "c", "d"], score)
    assert chosen == ["b", "d"]
    assert [r["added"] for r in rounds] == ["b", "d", None]
    assert rounds[0]["scores"] == pytest.approx({"a": 3.01, "b": 1.01, "c": 3.01, "d": 1.01})


def grasp_follows_object(n_demos: int, rng: np.random.Generator) -> DemoSet:
    """Demos whose gripper, over 8 steps, turns from identity to the yaw of object "a1" (drawn
    in ±90°; every other demo records a1's quaternion as −q, the same rotation) and moves with
    a1's position; a second object "b1" turns at random by up to ±0.5 rad and the motion
    ignores it. Every third demo is val, the rest train (IDENTITY-normalised: mm)."""
    up = np.array([0.0, 0.0, 1.0])
    index, scenes, trajs = [], [], []
    for i in range(n_demos):
        demo = f"d{i}"
        yaw = rng.uniform(-np.pi / 2, np.pi / 2)
        objects = {
            "a1": (rng.uniform(-300, 300, 3), quat_about_axis(up, yaw)),
            "b1": (rng.uniform(-300, 300, 3), quat_about_axis(up, rng.uniform(-0.5, 0.5))),
        }
        objects["a1"] = (objects["a1"][0], -objects["a1"][1] if i % 2 else objects["a1"][1])
        for name, (p, q) in objects.items():
            scenes.append(scene_row(demo, name, name[0], p, q, True))
        ramp = np.linspace(0.0, 1.0, 8)
        q = quat_about_axis(up, yaw * ramp)  # (8, 4)
        p = objects["a1"][0] * ramp[:, None] + rng.normal(0.0, 1.0, (8, 3))
        trajs.append(trajectories_frame([demo], np.concatenate([p, q], axis=1)[None], 12.5))
        index.append(
            dict(
                demo_id=demo,
                task="t",
                n_steps=8,
                split="val" if i % 3 == 2 else "train",
                source="test",
                source_demo=demo,
                has_orientation=True,
            )
        )
    world = DemoSet(pd.DataFrame(index), pd.DataFrame(scenes), pd.concat(trajs, ignore_index=True))
    return world.to_normalised(IDENTITY)


def test_ridge_regresses_the_grasp_orientation_on_the_objects_orientations(tmp_path) -> None:
    from tptraj.geometry import ndq

    demos = grasp_follows_object(36, np.random.default_rng(3))
    unseen = grasp_follows_object(12, np.random.default_rng(4))
    train, val = demos.split("train"), demos.split("val")
    truth = unseen.trajectory_array()

    def scores(model: RidgeBaseline) -> tuple[float, float]:
        pred = model.predict(unseen.without_trajectories()).set_index(["demo_id", "step"])
        order = pd.MultiIndex.from_product([unseen.demo_ids, range(truth.shape[1])])
        table = pred.loc[order, ["x", "y", "z", "qx", "qy", "qz", "qw"]]
        poses = table.to_numpy().reshape(truth.shape)
        return (
            float(np.linalg.norm(poses[..., :3] - truth[..., :3], axis=-1).mean()),
            float(ndq(poses[..., 3:], truth[..., 3:]).mean()),
        )

    rng = np.random.default_rng(0)
    config = RidgeConfig(lambdas=[1e-3, 1e-1, 10.0])
    blind = RidgeBaseline(config.model_copy(update={"orientation_features": "positions"}))
    blind_ade, blind_ndq = scores(blind.fit(train, val, rng))
    model = RidgeBaseline(config).fit(train, val, rng)
    ade, orientation_error = scores(model)
    assert ade == pytest.approx(blind_ade)  # the positions' regression is the same
    # the positions cannot tell the yaw; a1's quaternion, sign fixed, nearly can (the steps
    # before the last turn by a fraction of the yaw: not quite linear in a1's quaternion)
    assert blind_ndq > 0.2 and orientation_error < 0.1 * blind_ndq
    state = model.tasks_["t"]
    assert state.orientation is not None and set(model.tasks_["t"].info["val_ndq"]) == {
        repr(v) for v in config.lambdas
    }
    assert state.orientation.lam == min(
        config.lambdas, key=lambda v: state.info["val_ndq"][repr(v)]
    )
    model.save(tmp_path / "ridge")
    again = RidgeBaseline.load(tmp_path / "ridge")
    assert scores(again) == (ade, orientation_error)
