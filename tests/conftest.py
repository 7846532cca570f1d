"""Shared fixtures. Tests that run DVC make their own temporary git repos."""

from __future__ import annotations

import os
from typing import Any

# OpenBLAS threads on the small matrices of the classical models only contend on a shared
# 2-core machine (10× slower there); must be set before numpy loads OpenBLAS.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
import pytest

os.environ.setdefault("DVC_NO_ANALYTICS", "1")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The modules with a `slow` (end-to-end) test run first, each in its own order. Under
    `make test`'s pytest-xdist (`--dist loadfile`: a module stays on one worker, so its
    module-scoped DVC repo is built once; `--no-loadscope-reorder` keeps this order) the
    longest modules then start at once on different workers instead of one of them last."""
    slow = {item.path for item in items if item.get_closest_marker("slow") is not None}
    items.sort(key=lambda item: item.path not in slow)  # stable: False sorts first


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


# --- tiny synthetic demo sets for the model tests (baselines, contract test) ----------------


def scene_row(demo: str, name: str, kind: str, p: Any, q: Any, has_ori: bool) -> dict[str, Any]:
    """One SceneRow: object `name` of type `kind` at position p (3,), orientation q (4,)."""
    return dict(
        demo_id=demo,
        individual=name,
        object_type=kind,
        x=p[0],
        y=p[1],
        z=p[2],
        qx=q[0],
        qy=q[1],
        qz=q[2],
        qw=q[3],
        has_orientation=has_ori,
        fit_rms_mm=0.5,
        n_markers=4,
        n_frames=10,
    )


def make_tiny_lab(
    seed: int = 0, n_demos: int = 14, steps: tuple[int, int] = (20, 12), noise_mm: float = 1.0
):
    """World-unit DemoSet with two tasks whose trajectories follow the objects exactly:

    - `reach` (gripper and both objects oriented, T = steps[0]): from a fixed home pose to a
      grasp pose fixed in cup1's frame, then to a place pose fixed in box1's frame;
    - `push` (position-only, T = steps[1]): from home to a point 60 mm beside puck1.
    Objects lie on the table (y up) with random positions and yaw. Splits: the first 60 %
    train, then val, then test.
    """
    import pandas as pd

    from tptraj.data import trajectories_frame
    from tptraj.geometry import quat_about_axis, quat_multiply, quat_rotate, quat_slerp

    rng = np.random.default_rng(seed)
    up = np.array([0.0, 1.0, 0.0])
    home_p = np.array([-1700.0, -200.0, -1650.0])
    home_q = quat_about_axis(np.array([1.0, 0.0, 0.0]), 0.3)
    grasp_off, place_off = np.array([0.0, 80.0, 0.0]), np.array([30.0, 120.0, 10.0])
    grasp_q_off = quat_about_axis(np.array([0.0, 0.0, 1.0]), np.pi / 2)
    index, scenes, trajs = [], [], []
    n_train, n_val = int(0.6 * n_demos), int(0.2 * n_demos)

    for task, n_steps in zip(("reach", "push"), steps, strict=True):
        for i in range(n_demos):
            demo = f"{task}{i:03d}"
            split = "train" if i < n_train else "val" if i < n_train + n_val else "test"
            s = np.linspace(0.0, 1.0, n_steps)
            if task == "reach":
                cup_p = np.array([-1800 + 200 * rng.random(), -400.0, -1750 + 200 * rng.random()])
                box_p = np.array([-1600 + 200 * rng.random(), -400.0, -1550 + 200 * rng.random()])
                cup_q = quat_about_axis(up, rng.uniform(-1.0, 1.0))
                box_q = quat_about_axis(up, rng.uniform(-1.0, 1.0))
                grasp_p = cup_p + quat_rotate(cup_q, grasp_off)
                place_p = box_p + quat_rotate(box_q, place_off)
                grasp_q = quat_multiply(cup_q, grasp_q_off)
                place_q = quat_multiply(box_q, grasp_q_off)
                a = np.clip(2 * s, 0, 1)[:, None]
                b = np.clip(2 * s - 1, 0, 1)[:, None]
                p = (1 - a) * home_p + a * grasp_p + b * (place_p - grasp_p)
                q = np.where(
                    s[:, None] <= 0.5,
                    quat_slerp(home_q, grasp_q, np.clip(2 * s, 0, 1)),
                    quat_slerp(grasp_q, place_q, np.clip(2 * s - 1, 0, 1)),
                )
                scenes += [
                    scene_row(demo, "cup1", "cup", cup_p, cup_q, True),
                    scene_row(demo, "box1", "box", box_p, box_q, True),
                ]
                has_ori = True
            else:
                puck = np.array([-1800 + 300 * rng.random(), -400.0, -1750 + 300 * rng.random()])
                goal = puck + np.array([60.0, 20.0, 0.0])
                p = (1 - s[:, None]) * home_p + s[:, None] * goal
                q = np.tile([0.0, 0.0, 0.0, 1.0], (n_steps, 1))
                scenes.append(scene_row(demo, "puck1", "puck", puck, [0, 0, 0, 1.0], False))
                has_ori = False
            p = p + noise_mm * rng.normal(size=p.shape)
            trajs.append(trajectories_frame([demo], np.concatenate([p, q], 1)[None], 12.5))
            index.append(
                dict(
                    demo_id=demo,
                    task=task,
                    n_steps=n_steps,
                    split=split,
                    source="test",
                    source_demo=demo,
                    has_orientation=has_ori,
                )
            )
    from tptraj.data import DemoSet

    return DemoSet(
        index=pd.DataFrame(index),
        scenes=pd.DataFrame(scenes),
        trajectories=pd.concat(trajs, ignore_index=True),
    )


def normalised_splits(world):
    """(train, val, test) of a world DemoSet, normalised with stats fitted on train."""
    from tptraj.prep.normalise import fit_stats

    train = world.split("train")
    stats = fit_stats(train.trajectories)
    return tuple(world.split(s).to_normalised(stats) for s in ("train", "val", "test"))


@pytest.fixture(scope="session")
def tiny_lab():
    return make_tiny_lab()


# --- the synthetic lab, small (tptraj.sim): raw recordings + truth in a tmp dir -------------


class SmallLab:
    """A small simulated lab on disk: `.raw`, `.truth` (directories), `.params`, `.up_axis`."""

    def __init__(self, raw, truth, params, up_axis):
        self.raw = raw
        self.truth = truth
        self.params = params
        self.up_axis = up_axis


SMALL_LAB_PARAMS: dict[str, Any] = {"seed": 4242, "demos_per_task": 10, "fault_fraction": 0.2}


@pytest.fixture(scope="session")
def small_lab(tmp_path_factory) -> SmallLab:
    """10 demos per task (2 faulty per task: one glitch, one wrong_start), seed 4242, y up."""
    from schemas.params.simulate import SimulateParams
    from tptraj.sim.lab import simulate_lab, write_lab

    params = SimulateParams(**SMALL_LAB_PARAMS)
    root = tmp_path_factory.mktemp("small_lab")
    lab = simulate_lab(params, np.random.default_rng(params.seed), up_axis="y")
    write_lab(lab, root / "raw", root / "truth")
    return SmallLab(root / "raw", root / "truth", params, "y")


# --- the default synthetic lab through perception (simulate → triangulate → fit_poses) -------


class LabDemos:
    """The default lab (`SimulateParams()`: 40 demos per task) after perception, on disk:
    `.raw`, `.truth`, `.demos` (a DemoSet directory), `.perception` (the fit_poses report
    dict, with its `flagged` list), `.up_axis`."""

    def __init__(self, raw, truth, demos, perception, up_axis):
        self.raw = raw
        self.truth = truth
        self.demos = demos
        self.perception = perception
        self.up_axis = up_axis


@pytest.fixture(scope="session")
def lab_demos(tmp_path_factory) -> LabDemos:
    """Runs the simulate, triangulate and fit_poses functions (not the stage scripts) with
    default params into a tmp dir (~10 s on 2 cores)."""
    from schemas.params.perception import FitPosesParams, TriangulateParams
    from schemas.params.simulate import SimulateParams
    from tptraj.data import DemoSet
    from tptraj.perception.calibration import read_calibration, read_demos_csv
    from tptraj.perception.session import (
        fit_demos,
        read_demo_tracker,
        read_session,
        read_stereo_pair,
        triangulate_demos,
    )
    from tptraj.sim.lab import simulate_lab, write_lab

    params = SimulateParams()
    root = tmp_path_factory.mktemp("lab_demos")
    raw, truth = root / "raw", root / "truth"
    write_lab(simulate_lab(params, np.random.default_rng(params.seed), up_axis="y"), raw, truth)
    tri = TriangulateParams()
    calib = read_calibration(raw / "session" / "calibration.json")
    pairs = {
        d.demo_id: read_stereo_pair(raw, d, calib, tri) for d in read_demos_csv(raw / "demos.csv")
    }
    markers, _ = triangulate_demos(pairs, calib, tri)
    session = read_session(raw)
    tracks = {d.demo_id: read_demo_tracker(raw, d, session.tool) for d in session.demos}
    scenes, trajectories, index, report = fit_demos(markers, tracks, session, FitPosesParams())
    DemoSet(index=index, scenes=scenes, trajectories=trajectories).write(root / "demos")
    return LabDemos(raw, truth, root / "demos", report, "y")
