"""A tiny, exactly known recording session for the perception tests (independent of tptraj.sim,
so the readers and geometry are checked against hand-made truth too)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from tptraj.geometry import (
    invert_transform,
    matrix_to_pose,
    pose_to_matrix,
    quat_about_axis,
    quat_multiply,
    quat_normalise,
)
from tptraj.opencv_json import matrix_node

W, H = 1920, 1080
K = np.array([[1400.0, 0, 960.0], [0, 1400.0, 540.0], [0, 0, 1]])
D = np.array([-0.04, 0.01, 0.0, 0.0, 0.0])
R_STEREO = np.asarray(cv2.Rodrigues(np.array([0.01, -0.008, -0.002]))[0], dtype=np.float64)
T_STEREO = np.array([-120.0, 0.5, 0.3])
R_WC = np.array([[0.049, 0.601, 0.797], [-0.032, 0.799, -0.601], [-0.998, 0.004, 0.058]])
T_WORLD_CAM = np.eye(4)
T_WORLD_CAM[:3, :3] = np.linalg.svd(R_WC)[0] @ np.linalg.svd(R_WC)[2]
T_WORLD_CAM[:3, 3] = (-439.0, 311.0, -1792.0)
T_TOOL_TIP = pose_to_matrix(
    np.array([0.0, 0.0, 120.0]), quat_about_axis(np.array([0.0, 1.0, 0.0]), np.pi / 2)
)
CUP = {
    "a": [40.0, 0.0, 20.0],
    "b": [-20.0, 35.0, 20.0],
    "c": [-20.0, -35.0, 20.0],
    "d": [10.0, 5.0, -30.0],
    "e": [-10.0, -5.0, -30.0],
}
CUP_MARKERS = np.array(list(CUP.values()))
CUP_MARKERS -= CUP_MARKERS.mean(axis=0)
SENTINEL = "-3.697314E28"


def project(points_cam: np.ndarray, view: str) -> np.ndarray:
    """Pixels (N, 2) of left-camera points (N, 3) in the left or right camera."""
    if view == "left":
        rvec, tvec = np.zeros(3), np.zeros(3)
    else:
        rvec, tvec = np.asarray(cv2.Rodrigues(R_STEREO)[0], dtype=np.float64).ravel(), T_STEREO
    px, _ = cv2.projectPoints(points_cam.reshape(-1, 1, 3), rvec, tvec, K, D)
    return px.reshape(-1, 2)


def write_session(raw: Path, baseline_scale: float = 1.0) -> None:
    s = raw / "session"
    s.mkdir(parents=True, exist_ok=True)
    calib = {
        "format_version": 1,
        "units": "mm",
        "image_width": W,
        "image_height": H,
        "K1": matrix_node(K),
        "D1": matrix_node(D),
        "K2": matrix_node(K),
        "D2": matrix_node(D),
        "R": matrix_node(R_STEREO),
        "T": matrix_node((T_STEREO * baseline_scale).reshape(3, 1)),
        "rectified": False,
        "source": "tests.perception_synth",
        "rms_px": 0.3,
    }
    (s / "calibration.json").write_text(json.dumps(calib))
    (s / "camera_to_world.json").write_text(
        json.dumps(
            {
                "T_world_cam": matrix_node(T_WORLD_CAM),
                "units": "mm",
                "method": "synthetic",
                "residual_mm": 0.0,
            }
        )
    )
    (s / "templates.json").write_text(
        json.dumps(
            {"units": "mm", "templates": {"cup": dict(zip(CUP, CUP_MARKERS.tolist(), strict=True))}}
        )
    )
    (s / "gripper_tool.json").write_text(
        json.dumps({"units": "mm", "tool": "gripper", "T_tool_tip": matrix_node(T_TOOL_TIP)})
    )


def dlc_csv(
    keys: list[tuple[str, str]],
    xy: np.ndarray,
    lik: np.ndarray,
    scorer: str = "DLC_resnet50_labJan1shuffle1_1000",
    decimals: int = 4,
) -> str:
    """Multi-animal DLC CSV text; xy (F, K, 2) with NaN = empty cell, lik (F, K)."""
    cols = [c for _ in keys for c in ("x", "y", "likelihood")]
    lines = [
        "scorer," + ",".join([scorer] * len(cols)),
        "individuals," + ",".join(k[0] for k in keys for _ in range(3)),
        "bodyparts," + ",".join(k[1] for k in keys for _ in range(3)),
        "coords," + ",".join(cols),
    ]

    def cell(v: float) -> str:
        return "" if np.isnan(v) else f"{v:.{decimals}f}"

    for f in range(len(xy)):
        vals = [cell(v) for k in range(len(keys)) for v in (*xy[f, k], lik[f, k])]
        lines.append(f"{f}," + ",".join(vals))
    return "\n".join(lines) + "\n"


def ndi_csv(p: np.ndarray, q_xyzw: np.ndarray, valid: np.ndarray, tool: str = "gripper") -> str:
    """NDI Track CSV text (one tool, formats.md §4a) with sentinel poses where not valid."""
    head = [
        "Tools",
        "Port",
        "Frame",
        "Time [sec]",
        "Face",
        "State",
        "Q0",
        "Qx",
        "Qy",
        "Qz",
        "Tx",
        "Ty",
        "Tz",
        "Error",
        "Markers",
        "State",
        "Tx",
        "Ty",
        "Tz",
    ]
    lines = [",".join(head)]
    for i in range(len(p)):
        label = f"Port 0x01: {tool}  s/n:1234"
        if valid[i]:
            w = q_xyzw[i]
            pose = [w[3], w[0], w[1], w[2], *p[i], 0.25]
            vals = [f"{v:.6f}" for v in pose]
            state = "OK"
        else:
            vals = [SENTINEL] * 7 + ["0"]
            state = "Missing"
        lines.append(
            ",".join(
                [
                    "1",
                    label,
                    str(100 + 5 * i),
                    f"{1700000000 + i * 0.08:.3f}",
                    "1",
                    state,
                    *vals,
                    "1",
                    "OK",
                    "0",
                    "0",
                    "0",
                ]
            )
        )
    return "\n".join(lines) + "\n"


@dataclass
class DemoTruth:
    obj_p: np.ndarray  # (3,) world
    obj_q: np.ndarray  # (4,) world
    tip_p: np.ndarray  # (N, 3) world
    tip_q: np.ndarray  # (N, 4)
    markers_cam: np.ndarray  # (M, 3)


def write_demo(
    raw: Path,
    demo_id: str,
    rng: np.random.Generator,
    n: int = 40,
    noise_px: float = 0.0,
    gaps: tuple[tuple[int, int], ...] = (),
) -> DemoTruth:
    """One demo with a static cup; the gripper reaches it at 3/4 of the demo."""
    q_cam = quat_normalise(rng.normal(size=4))
    p_cam = np.array([rng.uniform(-150, 150), rng.uniform(-100, 100), rng.uniform(850, 1050)])
    T_cam_obj = pose_to_matrix(p_cam, q_cam)
    markers_cam = CUP_MARKERS @ T_cam_obj[:3, :3].T + p_cam
    obj_p, obj_q = matrix_to_pose(T_WORLD_CAM @ T_cam_obj)
    s = np.clip(np.arange(n) / (0.75 * n), 0, 1)[:, None]
    start = obj_p + np.array([300.0, 200.0, -150.0])
    tip_p = (1 - s) * start + s * obj_p
    ang = 0.6 * np.arange(n) / n
    tip_q = quat_multiply(
        quat_about_axis(np.array([0.0, 0.0, 1.0]), ang),
        np.tile(quat_normalise(np.array([0.1, 0.2, 0.3, 0.9])), (n, 1)),
    )
    tool = pose_to_matrix(tip_p, tip_q) @ invert_transform(T_TOOL_TIP)
    tool_p, tool_q = matrix_to_pose(tool)
    valid = np.ones(n, bool)
    for a, b in gaps:
        valid[a:b] = False
    d = raw / demo_id
    d.mkdir(parents=True, exist_ok=True)
    keys = [("cup1", m) for m in CUP]
    for view in ("left", "right"):
        px = np.tile(project(markers_cam, view), (n, 1, 1))
        px = px + rng.normal(scale=noise_px, size=px.shape) if noise_px else px
        (d / f"{view}.csv").write_text(dlc_csv(keys, px, np.full((n, len(keys)), 0.99)))
    (d / "gripper.csv").write_text(ndi_csv(tool_p, tool_q, valid))
    return DemoTruth(obj_p, obj_q, tip_p, tip_q, markers_cam)


def write_lab(
    raw: Path,
    n_demos: int,
    seed: int,
    noise_px: float = 0.0,
    gaps: dict[int, tuple[tuple[int, int], ...]] | None = None,
) -> list[DemoTruth]:
    write_session(raw)
    rng = np.random.default_rng(seed)
    rows = ["demo_id,task,individuals,notes"]
    truths = []
    for i in range(n_demos):
        truths.append(
            write_demo(raw, f"d{i:02d}", rng, noise_px=noise_px, gaps=(gaps or {}).get(i, ()))
        )
        rows.append(f"d{i:02d},pick,cup1=cup,")
    (raw / "demos.csv").write_text("\n".join(rows) + "\n")
    return truths
