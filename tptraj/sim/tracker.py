"""The optical tracker (NDI Polaris) recording the gripper's tool: noise, drop-outs, frame
counter and timestamps, and the tracking glitches of faulty demos.

The tool pose is the tip pose · T_tool_tip⁻¹ (gripper_tool.json: tool pose · T_tool_tip =
tip pose). One row per camera frame: row k ↔ camera frame k.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from schemas.params.simulate import NdiParams
from tptraj.geometry import (
    FloatArray,
    apply_transform,
    invert_transform,
    matrix_to_pose,
    pose_to_matrix,
    quat_about_axis,
    quat_continuous,
    quat_multiply,
)
from tptraj.sim.camera import markov_runs

TOOL_NAME = "gripper"
EDGE_ROWS = 3
TOOL_SERIAL = "3A5F1200"
# passive marker spheres in the tool frame (mm)
TOOL_MARKERS = np.array([[0.0, 0.0, 0.0], [0.0, 50.0, 0.0], [35.0, 88.0, 0.0], [-30.0, 110.0, 0.0]])


def tool_to_tip() -> FloatArray:
    """T_tool_tip (4, 4): the tip 160 mm out along the tool's z, rotated 90° about its y."""
    q = quat_about_axis(np.array([0.0, 1.0, 0.0]), np.deg2rad(90.0))
    return pose_to_matrix(np.array([12.0, 35.0, 160.0]), q)


@dataclass(frozen=True)
class NdiRecording:
    frame: np.ndarray  # (T,) int sensor frame counter
    time: FloatArray  # (T,) Unix epoch seconds
    ok: np.ndarray  # (T,) bool: False = Missing
    pos: FloatArray  # (T, 3) tool position, world mm
    quat: FloatArray  # (T, 4) tool orientation, scalar-last
    error: FloatArray  # (T,) RMS marker residual (mm)
    markers: FloatArray  # (T, 4, 3) marker positions, world mm
    marker_off_angle: np.ndarray  # (T, 4) bool


def record_tool(
    tip_pos: FloatArray,
    tip_quat: FloatArray,
    params: NdiParams,
    fps: float,
    t0: float,
    rng: np.random.Generator,
    glitch: tuple[int, int, FloatArray] | None = None,
) -> NdiRecording:
    """Simulate the tracker's log of the tool at the camera frames.

    tip_pos (T, 3), tip_quat (T, 4): the true tip pose in world; t0: Unix time of frame 0;
    glitch: (first, last, offset (3,)) shifts the recorded tool positions of those frames.
    """
    n = len(tip_pos)
    tool = pose_to_matrix(tip_pos, tip_quat) @ invert_transform(tool_to_tip())
    pos, quat = matrix_to_pose(tool)
    rv = np.deg2rad(rng.normal(0.0, params.orientation_noise_deg, (n, 3)))
    angle = np.linalg.norm(rv, axis=1)
    dq = quat_about_axis(rv / np.maximum(angle, 1e-12)[:, None], angle)
    quat = quat_continuous(quat_multiply(quat, dq))
    pos = pos + rng.normal(0.0, params.position_noise_mm, (n, 3))
    ok = ~markov_runs(np.full((n, 1), params.missing_enter), params.missing_mean_run, rng)[:, 0]
    # drop-outs spare the first and last EDGE_ROWS rows: the recorded start and end points
    # (what the outlier filter tests) are then the true ones, not a frame inside the motion
    ok[:EDGE_ROWS] = True
    ok[-EDGE_ROWS:] = True
    if glitch is not None:
        first, last, offset = glitch
        pos[first : last + 1] += offset
        ok[first : last + 1] = True
    step = params.sensor_hz / fps
    frame = int(rng.integers(10_000, 900_000)) + np.floor(np.arange(n) * step + 0.5).astype(int)
    time = t0 + np.arange(n) / fps + rng.uniform(-0.002, 0.002, n)
    error = rng.uniform(0.2, 0.45, n)
    markers = apply_transform(pose_to_matrix(pos, quat)[:, None], TOOL_MARKERS[None])
    off_angle = rng.uniform(0.0, 1.0, (n, len(TOOL_MARKERS))) < 0.01
    return NdiRecording(frame, time, ok, pos, quat, error, markers, off_angle)
