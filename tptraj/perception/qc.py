"""Perception outputs against the synthetic lab's truth (data/truth, docs/architecture.md §4):
the numbers the tests pin and the benchmark prints. Pure functions on DataFrames."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from tptraj.geometry import axis_vector, quat_angle, wrap_angle, yaw_about

XYZ = ["x", "y", "z"]
QUAT = ["qx", "qy", "qz", "qw"]
CLEAN_STATES = ("visible",)


def depth_sigma_mm(
    z_mm: np.ndarray, focal_px: float, baseline_mm: float, pixel_sigma_px: float
) -> np.ndarray:
    """Stereo depth noise σ_Z = Z² σ_d / (f B), σ_d = √2 σ_px (formats.md §7)."""
    return z_mm**2 * np.sqrt(2.0) * pixel_sigma_px / (focal_px * baseline_mm)


def marker_errors(markers: pd.DataFrame, truth: pd.DataFrame) -> pd.DataFrame:
    """Accepted markers joined with truth/markers.parquet: columns err_mm (3D), err_z_mm
    (camera depth), z_true and the truth's per-view states (when the truth has them)."""
    keys = ["demo_id", "frame", "individual", "bodypart"]
    j = markers.merge(truth, on=keys, suffixes=("", "_t"), validate="one_to_one")
    d = j[XYZ].to_numpy() - j[[f"{c}_t" for c in XYZ]].to_numpy()
    out = j[keys].copy()
    out["err_mm"] = np.linalg.norm(d, axis=1)
    out["err_z_mm"] = d[:, 2]
    out["z_true"] = j["z_t"].to_numpy()
    for col in ("state_left", "state_right"):
        if col in j:
            out[col] = j[col].to_numpy()
    return out


def object_errors(scenes: pd.DataFrame, truth: pd.DataFrame, up_axis: str) -> pd.DataFrame:
    """Initial poses vs truth/objects.parquet: position error (mm), rotation angle and yaw
    about the up axis (deg)."""
    j = scenes.merge(
        truth, on=["demo_id", "individual"], suffixes=("", "_t"), validate="one_to_one"
    )
    q, qt = j[QUAT].to_numpy(), j[[f"{c}_t" for c in QUAT]].to_numpy()
    up = axis_vector(up_axis)
    dyaw = wrap_angle(yaw_about(q, up) - yaw_about(qt, up))
    return pd.DataFrame(
        {
            "demo_id": j["demo_id"],
            "individual": j["individual"],
            "object_type": j["object_type"],
            "pos_mm": np.linalg.norm(
                j[XYZ].to_numpy() - j[[f"{c}_t" for c in XYZ]].to_numpy(), axis=1
            ),
            "angle_deg": np.degrees(quat_angle(q, qt)),
            "yaw_deg": np.degrees(np.abs(dyaw)),
        }
    )


def gripper_errors(trajectories: pd.DataFrame, truth: pd.DataFrame) -> pd.DataFrame:
    """Tip positions vs truth/trajectories.parquet per (demo_id, step): err_mm."""
    j = trajectories.merge(
        truth, on=["demo_id", "step"], suffixes=("", "_t"), validate="one_to_one"
    )
    return pd.DataFrame(
        {
            "demo_id": j["demo_id"],
            "step": j["step"],
            "err_mm": np.linalg.norm(
                j[XYZ].to_numpy() - j[[f"{c}_t" for c in XYZ]].to_numpy(), axis=1
            ),
        }
    )


def summary(
    markers: pd.DataFrame,
    objects: pd.DataFrame,
    gripper: pd.DataFrame,
    faulty: set[str],
    depth_sigma: np.ndarray | None = None,
) -> dict[str, Any]:
    """Medians and 95th percentiles of the three error tables (gripper: clean demos only)."""
    clean = np.ones(len(markers), bool)
    for col in ("state_left", "state_right"):
        if col in markers:
            clean &= markers[col].isin(CLEAN_STATES).to_numpy()
    g = gripper[~gripper["demo_id"].isin(faulty)]["err_mm"].to_numpy()
    out: dict[str, Any] = {
        "markers_median_mm": float(np.median(markers["err_mm"])),
        "markers_p95_mm": float(np.percentile(markers["err_mm"], 95)),
        "markers_clean_median_mm": float(np.median(markers["err_mm"][clean])),
        "markers_clean_p95_mm": float(np.percentile(markers["err_mm"][clean], 95)),
        "markers_median_depth_mm": float(np.median(markers["z_true"])),
        "objects_pos_median_mm": float(np.median(objects["pos_mm"])),
        "objects_pos_p95_mm": float(np.percentile(objects["pos_mm"], 95)),
        "objects_yaw_median_deg": float(np.median(objects["yaw_deg"])),
        "objects_yaw_p95_deg": float(np.percentile(objects["yaw_deg"], 95)),
        "objects_angle_median_deg": float(np.median(objects["angle_deg"])),
        "gripper_clean_median_mm": float(np.median(g)),
        "gripper_clean_p95_mm": float(np.percentile(g, 95)),
    }
    if depth_sigma is not None:
        ratio = np.abs(markers["err_z_mm"].to_numpy()[clean]) / depth_sigma[clean]
        # |N(0, 1)|: median 0.674, p95 1.96
        out["depth_error_over_sigma_median"] = float(np.median(ratio))
        out["depth_error_over_sigma_p95"] = float(np.percentile(ratio, 95))
    return out
