"""Session files: stereo calibration, camera→world, marker templates, gripper tool, demos.csv
(docs/architecture.md §3, formats.md §3). Every check raises `CalibrationError` naming the file,
the node and the expected value."""

from __future__ import annotations

import csv
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tptraj.geometry import FloatArray, check_rotation_matrix, collinearity_ratio
from tptraj.io import open_text, read_json, separator_problem
from tptraj.opencv_json import parse_matrix_node

DIST_LENGTHS = (4, 5, 8, 12, 14)
BASELINE_RANGE_MM = (50.0, 500.0)
# a text round-trip of the rotation (formats.md §3) costs some digits
ORTHO_TOL = 1e-5


class CalibrationError(ValueError):
    """A session file breaks a rule of formats.md §3 / docs/architecture.md §3."""


@dataclass(frozen=True)
class StereoCalibration:
    """X_right = R · X_left + T (mm). K: (3, 3); D: (n,) with n in DIST_LENGTHS."""

    K1: FloatArray
    D1: FloatArray
    K2: FloatArray
    D2: FloatArray
    R: FloatArray
    T: FloatArray  # (3,)
    image_width: int
    image_height: int
    rectified: bool
    source: str


def _node(doc: dict[str, Any], key: str, path: str) -> np.ndarray:
    try:
        return parse_matrix_node(doc.get(key), key, path)
    except ValueError as err:
        raise CalibrationError(str(err)) from err


def _shape(a: np.ndarray, shapes: tuple[tuple[int, int], ...], key: str, path: str) -> None:
    if a.shape not in shapes:
        raise CalibrationError(
            f"{path}: node '{key}': expected shape "
            f"{' or '.join(f'{r}x{c}' for r, c in shapes)}, got "
            f"{a.shape[0]}x{a.shape[1]}"
        )


def _check_rotation(rot: np.ndarray, key: str, path: str) -> None:
    try:
        check_rotation_matrix(rot, f"{path}: node '{key}'", tol=ORTHO_TOL)
    except ValueError as err:
        raise CalibrationError(str(err)) from err


def read_calibration(path: str | Path) -> StereoCalibration:
    """Read and validate calibration.json (OpenCV FileStorage JSON)."""
    p = str(path)
    doc = read_json(path)
    if not isinstance(doc, dict):
        raise CalibrationError(f"{p}: expected a JSON object, got {type(doc).__name__}")
    for key in ("format_version", "units", "image_width", "image_height", "rectified", "source"):
        if doc.get(key) is None:
            raise CalibrationError(f"{p}: field '{key}' missing (required by formats.md §3)")
    if doc["units"] != "mm":
        raise CalibrationError(f"{p}: field 'units': expected 'mm', got {doc['units']!r}")
    w, h = doc["image_width"], doc["image_height"]
    for key, v in (("image_width", w), ("image_height", h)):
        if not isinstance(v, int) or isinstance(v, bool) or v <= 0:
            raise CalibrationError(f"{p}: field '{key}': expected a positive integer, got {v!r}")
    mats = {k: _node(doc, k, p) for k in ("K1", "D1", "K2", "D2", "R", "T")}
    for k in ("K1", "K2"):
        K = mats[k]
        _shape(K, ((3, 3),), k, p)
        if not np.allclose(K[2], [0, 0, 1]):
            raise CalibrationError(
                f"{p}: node '{k}': bottom row expected (0, 0, 1), got {K[2].tolist()}"
            )
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise CalibrationError(
                f"{p}: node '{k}': expected fx > 0 and fy > 0, got fx={K[0, 0]}, fy={K[1, 1]}"
            )
        if not (0 <= K[0, 2] <= w and 0 <= K[1, 2] <= h):
            raise CalibrationError(
                f"{p}: node '{k}': principal point ({K[0, 2]}, {K[1, 2]}) outside the image {w}x{h}"
            )
        if abs(K[0, 0] / K[1, 1] - 1) > 0.02:
            warnings.warn(
                f"{p}: node '{k}': fx/fy = {K[0, 0] / K[1, 1]:.4f} differs from 1 by more than 2 %",
                stacklevel=2,
            )
    for k in ("D1", "D2"):
        D = mats[k]
        if min(D.shape) != 1 or D.size not in DIST_LENGTHS:
            raise CalibrationError(
                f"{p}: node '{k}': expected 1xn with n in {DIST_LENGTHS}, "
                f"got {D.shape[0]}x{D.shape[1]}"
            )
    _shape(mats["R"], ((3, 3),), "R", p)
    _check_rotation(mats["R"], "R", p)
    _shape(mats["T"], ((3, 1), (1, 3)), "T", p)
    T = mats["T"].ravel()
    base = float(np.linalg.norm(T))
    lo, hi = BASELINE_RANGE_MM
    if not lo <= base <= hi:
        hint = " (a file in metres?)" if base < lo / 100 else ""
        raise CalibrationError(
            f"{p}: node 'T': baseline ‖T‖ = {base:.4g} mm outside {lo:g}-{hi:g} mm{hint}"
        )
    rectified = doc["rectified"]
    # OpenCV's FileStorage has no boolean: it writes a bool (`fs.write("rectified", False)`, or
    # C++'s `fs << "rectified" << false`) as the integer 0 or 1 (and a JSON bool is an int)
    if not (isinstance(rectified, int) and rectified in (0, 1)):
        raise CalibrationError(
            f"{p}: field 'rectified': expected true/false (or 1/0, as OpenCV's FileStorage "
            f"writes a bool), got {rectified!r}"
        )
    rectified = bool(rectified)
    if rectified and (
        np.any(mats["D1"] != 0) or np.any(mats["D2"] != 0) or not np.allclose(mats["R"], np.eye(3))
    ):
        raise CalibrationError(
            f"{p}: field 'rectified' is true but D1/D2 are not zero or R is "
            "not the identity (expected rectified parameters)"
        )
    rms = doc.get("rms_px")
    if isinstance(rms, int | float) and rms > 1:
        warnings.warn(f"{p}: rms_px = {rms} > 1 px", stacklevel=2)
    return StereoCalibration(
        mats["K1"],
        mats["D1"].ravel(),
        mats["K2"],
        mats["D2"].ravel(),
        mats["R"],
        T,
        w,
        h,
        rectified,
        str(doc["source"]),
    )


def _rigid4(doc: dict[str, Any], keys: tuple[str, ...], path: str) -> np.ndarray:
    key = next((k for k in keys if k in doc), keys[0])
    m = _node(doc, key, path)
    _shape(m, ((4, 4),), key, path)
    if not np.allclose(m[3], [0, 0, 0, 1]):
        raise CalibrationError(
            f"{path}: node '{key}': bottom row expected (0, 0, 0, 1), got {m[3].tolist()}"
        )
    _check_rotation(m[:3, :3], key, path)
    return m


def _units_mm(doc: Any, path: str) -> dict[str, Any]:
    if not isinstance(doc, dict):
        raise CalibrationError(f"{path}: expected a JSON object, got {type(doc).__name__}")
    if doc.get("units") != "mm":
        raise CalibrationError(f"{path}: field 'units': expected 'mm', got {doc.get('units')!r}")
    return doc


def read_camera_to_world(path: str | Path) -> FloatArray:
    """T_world_cam (4, 4) from camera_to_world.json (key T_world_cam or T_ndi_cam)."""
    p = str(path)
    return _rigid4(_units_mm(read_json(path), p), ("T_world_cam", "T_ndi_cam"), p)


def read_gripper_tool(path: str | Path) -> tuple[str, FloatArray]:
    """(tracker tool name, T_tool_tip (4, 4)) from gripper_tool.json."""
    p = str(path)
    doc = _units_mm(read_json(path), p)
    tool = doc.get("tool")
    if not isinstance(tool, str) or not tool:
        raise CalibrationError(f"{p}: field 'tool': expected the tracker tool name, got {tool!r}")
    return tool, _rigid4(doc, ("T_tool_tip",), p)


def read_templates(path: str | Path, min_ratio: float = 0.05) -> dict[str, dict[str, FloatArray]]:
    """object_type -> marker name -> (3,) position in the object frame (mm).

    Rejects templates with < 3 markers or (near-)collinear markers, and non-finite values.
    """
    p = str(path)
    doc = _units_mm(read_json(path), p)
    templates = doc.get("templates")
    if not isinstance(templates, dict) or not templates:
        raise CalibrationError(
            f"{p}: field 'templates': expected a non-empty object "
            f"type -> markers mapping, got {templates!r:.80}"
        )
    out: dict[str, dict[str, FloatArray]] = {}
    for otype, markers in templates.items():
        if not isinstance(markers, dict) or len(markers) < 3:
            n = len(markers) if isinstance(markers, dict) else type(markers).__name__
            raise CalibrationError(f"{p}: templates.{otype}: expected ≥ 3 markers, got {n}")
        pts = {}
        for name, xyz in markers.items():
            try:
                a = np.asarray(xyz, dtype=np.float64) if isinstance(xyz, list) else np.zeros(0)
            except (TypeError, ValueError):
                a = np.zeros(0)
            if a.shape != (3,) or not np.all(np.isfinite(a)):
                raise CalibrationError(
                    f"{p}: templates.{otype}.{name}: expected [x, y, z] finite mm, got {xyz!r}"
                )
            pts[name] = a
        ratio = collinearity_ratio(np.stack(list(pts.values())))
        if ratio <= min_ratio:
            raise CalibrationError(
                f"{p}: templates.{otype}: markers are collinear "
                f"(σ2/σ1 = {ratio:.3g}, expected > {min_ratio})"
            )
        out[otype] = pts
    return out


@dataclass(frozen=True)
class DemoEntry:
    demo_id: str
    task: str
    individuals: dict[str, str]  # instance -> object type
    notes: str


def read_demos_csv(path: str | Path) -> list[DemoEntry]:
    """demos.csv: `demo_id,task,individuals,notes`, individuals as `inst=type;inst=type`."""
    p = str(path)
    with open_text(path) as handle:
        rows = list(csv.reader(handle))
    if rows and (problem := separator_problem(",".join(rows[0]))):
        raise CalibrationError(f"{p}: row 1: {problem}")
    expected = ["demo_id", "task", "individuals", "notes"]
    if not rows or [c.strip() for c in rows[0]] != expected:
        raise CalibrationError(
            f"{p}: row 1: expected header {','.join(expected)}, got "
            f"{','.join(rows[0]) if rows else '(empty file)'}"
        )
    out, seen = [], set()
    for r, cells in enumerate(rows[1:], start=2):
        if not cells:
            continue
        if len(cells) != 4:
            raise CalibrationError(f"{p}: row {r}: expected 4 columns, got {len(cells)}")
        demo, task, inds, notes = (c.strip() for c in cells)
        if not demo or demo in seen:
            raise CalibrationError(
                f"{p}: row {r} column 1: expected a unique non-empty demo_id, got {demo!r}"
            )
        if not task:
            raise CalibrationError(f"{p}: row {r} column 2: expected a task name, got ''")
        seen.add(demo)
        pairs: dict[str, str] = {}
        for item in filter(None, (s.strip() for s in inds.split(";"))):
            inst, sep, otype = item.partition("=")
            if not sep or not inst.strip() or not otype.strip() or inst.strip() in pairs:
                raise CalibrationError(
                    f"{p}: row {r} column 3: expected unique "
                    f"'instance=type' pairs separated by ';', got {item!r}"
                )
            pairs[inst.strip()] = otype.strip()
        if not pairs:
            raise CalibrationError(f"{p}: row {r} column 3: expected ≥ 1 'instance=type' pair")
        out.append(DemoEntry(demo, task, pairs, notes))
    if not out:
        raise CalibrationError(f"{p}: no demo rows (expected ≥ 1 after the header)")
    return out
