"""Small synthetic DemoSets for the preprocessing tests (and tests of the builder itself).

Each demo follows its task's canonical path f(φ) (mm, around the thesis lab's offsets)
through a random monotone time warp φ_d(t) of the canonical phase, so the true
correspondence between two demos is known: φ_a(i) = φ_b(j).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from schemas.contract import validate_frame
from schemas.demos import IndexRow, SceneRow, TrajectoryRow
from tptraj.data import POSE, DemoSet
from tptraj.geometry import quat_about_axis, quat_multiply, quat_normalise

RATE_HZ = 12.5
ORIGIN = np.array([-1700.0, -400.0, -1600.0])


def canonical_path(phase: np.ndarray, task_seed: int) -> np.ndarray:
    """Positions (T, 3) of a task's canonical reach-lift-place motion at phases (T,)."""
    r = np.random.default_rng(task_seed)
    start, end = ORIGIN + r.uniform(-150, 150, 3), ORIGIN + r.uniform(-150, 150, 3)
    lift = np.array([0.0, 250.0, 0.0])
    s = 0.5 - 0.5 * np.cos(np.pi * phase)  # ease in/out: the speed has a bell shape
    bump = np.sin(np.pi * phase) ** 2
    return start + s[:, None] * (end - start) + bump[:, None] * lift


def random_phase(n: int, rng: np.random.Generator) -> np.ndarray:
    """A smooth strictly increasing warp (n,) from 0 to 1 with varying local speed."""
    u = np.linspace(0.0, 1.0, n)
    w = 1.0 + 0.4 * np.sin(2 * np.pi * (u * rng.uniform(0.5, 1.5) + rng.uniform()))
    phi = np.concatenate([[0.0], np.cumsum(w[:-1])])
    return phi / phi[-1]


def make_demos(
    rng: np.random.Generator,
    tasks: dict[str, int],
    n_range: tuple[int, int] = (60, 90),
    noise_mm: float = 2.0,
    position_only: tuple[str, ...] = (),
) -> tuple[DemoSet, dict[str, np.ndarray]]:
    """A world-mm DemoSet with `tasks[name]` demos per task, two objects per scene (the
    second position-only), and the true phase (T,) of every demo."""
    index, scenes, trajs, phases = [], [], [], {}
    for k, (task, count) in enumerate(sorted(tasks.items())):
        for d in range(count):
            demo_id = f"{task}_{d:03d}"
            n = int(rng.integers(n_range[0], n_range[1] + 1))
            phi = random_phase(n, rng)
            phases[demo_id] = phi
            pos = canonical_path(phi, 100 + k) + rng.normal(0, noise_mm, 3)
            has_q = task not in position_only
            if has_q:
                q = quat_multiply(
                    quat_about_axis(np.array([0.0, 1.0, 0.0]), 2 * np.pi * phi),
                    quat_normalise(np.array([0.1, 0.2, 0.0, 1.0])),
                )
            else:
                q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
            frame = pd.DataFrame(np.hstack([pos, q]), columns=POSE)
            frame.insert(0, "t", np.arange(n) / RATE_HZ)
            frame.insert(0, "step", np.arange(n, dtype=np.int64))
            frame.insert(0, "demo_id", demo_id)
            trajs.append(frame)
            yaw = rng.uniform(0, 2 * np.pi)
            q_obj = quat_about_axis(np.array([0.0, 1.0, 0.0]), yaw)
            for name, obj_type, obj_q, known in (
                ("cup1", "cup", q_obj, True),
                ("puck1", "puck", np.array([0, 0, 0, 1.0]), False),
            ):
                p = ORIGIN + rng.uniform(-200, 200, 3)
                scenes.append(
                    {
                        "demo_id": demo_id,
                        "individual": name,
                        "object_type": obj_type,
                        "x": p[0],
                        "y": p[1],
                        "z": p[2],
                        "qx": obj_q[0],
                        "qy": obj_q[1],
                        "qz": obj_q[2],
                        "qw": obj_q[3],
                        "has_orientation": known,
                        "fit_rms_mm": 0.5,
                        "n_markers": 4,
                        "n_frames": 10,
                    }
                )
            index.append(
                {
                    "demo_id": demo_id,
                    "task": task,
                    "n_steps": n,
                    "split": "unassigned",
                    "source": "simulate",
                    "source_demo": demo_id,
                    "has_orientation": has_q,
                }
            )
    return DemoSet(
        index=pd.DataFrame(index),
        scenes=pd.DataFrame(scenes),
        trajectories=pd.concat(trajs, ignore_index=True),
    ), phases


def test_builder_makes_valid_artifacts(rng: np.random.Generator) -> None:
    demos, phases = make_demos(rng, {"a": 3, "b": 2}, position_only=("b",))
    validate_frame(demos.index, IndexRow)
    validate_frame(demos.scenes, SceneRow)
    assert demos.trajectories is not None
    validate_frame(demos.trajectories, TrajectoryRow)
    assert len(demos) == 5 and set(phases) == set(demos.demo_ids)
    for phi in phases.values():
        assert phi[0] == 0.0 and phi[-1] == 1.0 and np.all(np.diff(phi) > 0)
