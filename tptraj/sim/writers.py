"""Writers of the real lab formats (formats.md): DeepLabCut multi-animal CSV, NDI Track CSV,
the NDI CAPI sample's CSV, the session JSON files and demos.csv. Text is built in memory with
fixed float formatting so the same inputs always give the same bytes.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

from tptraj.geometry import FloatArray
from tptraj.io import write_json, write_text_atomic
from tptraj.opencv_json import matrix_node
from tptraj.sim.camera import StereoRig
from tptraj.sim.scene import Template
from tptraj.sim.tracker import TOOL_NAME, TOOL_SERIAL, NdiRecording

DLC_SCORER = "DLC_resnet50_tptrajsimJan29shuffle1_100000"
NDI_SENTINEL = "-3.697314E+28"


def _fmt(values: FloatArray, spec: str) -> np.ndarray:
    """Strings of `values` (any shape) in printf format `spec`; NaN -> empty cell."""
    flat = np.asarray(values, dtype=np.float64).ravel()
    out = np.array([spec % v if v == v else "" for v in flat.tolist()], dtype=object)
    return out.reshape(np.shape(values))


def dlc_csv(
    columns: Sequence[tuple[str, str]], values: FloatArray, scorer: str = DLC_SCORER
) -> str:
    """A DLC multi-animal CSV (formats.md §1.2) as text.

    columns: (individual, bodypart) per tracked point, M of them; values: (T, M, 3) x, y,
    likelihood with NaN for empty cells. Header rows scorer / individuals / bodyparts / coords,
    then one row per frame starting with the integer frame index.
    """
    n, m, _ = values.shape
    if len(columns) != m:
        raise ValueError(f"dlc_csv: {len(columns)} columns for {m} tracked points")
    head = [
        ["scorer"] + [scorer] * (3 * m),
        ["individuals"] + [ind for ind, _ in columns for _ in range(3)],
        ["bodyparts"] + [bp for _, bp in columns for _ in range(3)],
        ["coords"] + ["x", "y", "likelihood"] * m,
    ]
    cells = np.empty((n, m, 3), dtype=object)
    cells[..., :2] = _fmt(values[..., :2], "%.3f")
    cells[..., 2] = _fmt(values[..., 2], "%.4f")
    # DLC writes its 'not detected' placeholder as 0.0
    zero = (values[..., 0] == 0.0) & (values[..., 1] == 0.0) & (values[..., 2] == 0.0)
    cells[zero] = "0.0"
    lines = [",".join(row) for row in head]
    rows = cells.reshape(n, 3 * m)
    lines += [f"{i}," + ",".join(row) for i, row in enumerate(rows.tolist())]
    return "\n".join(lines) + "\n"


def ndi_track_csv(rec: NdiRecording, port: str = "0x01") -> str:
    """An NDI Track CSV export (formats.md §4a) of one tool as text.

    Header: Tools, the port label, Frame, Time [sec], Face, State, Q0, Qx, Qy, Qz, Tx, Ty, Tz,
    Error, Markers, then State, Tx, Ty, Tz per marker. Each row starts with the tool count and
    repeats the port label. Missing rows hold the sentinel with Error 0.
    """
    label = f"Port {port}: {TOOL_NAME}  s/n:{TOOL_SERIAL}"
    n_markers = rec.markers.shape[1]
    header = [
        "Tools",
        label,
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
    ] + ["State", "Tx", "Ty", "Tz"] * n_markers
    q = _fmt(np.concatenate([rec.quat[:, 3:4], rec.quat[:, :3]], axis=1), "%.6f")
    t = _fmt(rec.pos, "%.3f")
    err = _fmt(rec.error, "%.4f")
    mk = _fmt(rec.markers, "%.3f")
    times = _fmt(rec.time, "%.3f")
    lines = [",".join(header)]
    for k in range(len(rec.frame)):
        head = ["1", label, str(int(rec.frame[k])), times[k], "1"]
        if rec.ok[k]:
            body = ["OK", *q[k], *t[k], err[k], str(n_markers)]
            for j in range(n_markers):
                body += ["Off Angle" if rec.marker_off_angle[k, j] else "OK", *mk[k, j]]
        else:
            body = ["Missing"] + [NDI_SENTINEL] * 7 + ["0", str(n_markers)]
            body += ["Missing", NDI_SENTINEL, NDI_SENTINEL, NDI_SENTINEL] * n_markers
        lines.append(",".join(head + body))
    return "\n".join(lines) + "\n"


def ndi_capi_csv(rec: NdiRecording, port_handle: int = 1) -> str:
    """The NDI CAPI sample's CSV (formats.md §4b) of one tool as text, as its `writeCSV` lays
    it out: `#Tools`, then ToolInfo, Frame#, PortHandle, Face#, TransformStatus, Q0…Tz, Error,
    #Markers and Marker<m>.Status, Tx, Ty, Tz per marker. A missing transform is `Missing`
    and 8 empty fields, a missing marker its status and 3 empty fields."""
    n_markers = rec.markers.shape[1]
    header = ["#Tools", "ToolInfo", "Frame#", "PortHandle", "Face#", "TransformStatus"]
    header += ["Q0", "Qx", "Qy", "Qz", "Tx", "Ty", "Tz", "Error", "#Markers"]
    for m in range(n_markers):
        header += [f"Marker{m}.Status", "Tx", "Ty", "Tz"]
    q = _fmt(np.concatenate([rec.quat[:, 3:4], rec.quat[:, :3]], axis=1), "%.6f")
    t = _fmt(rec.pos, "%.3f")
    err = _fmt(rec.error, "%.4f")
    mk = _fmt(rec.markers, "%.3f")
    lines = [",".join(header)]
    for k in range(len(rec.frame)):
        row = ["1", f"{TOOL_NAME} s/n:{TOOL_SERIAL}", str(int(rec.frame[k])), f"Port:{port_handle}"]
        if rec.ok[k]:
            row += ["1", "Enabled", *q[k], *t[k], err[k], str(n_markers)]
            for j in range(n_markers):
                row += ["OutOfVolume" if rec.marker_off_angle[k, j] else "OK", *mk[k, j]]
        else:
            row += ["1", "Missing", *[""] * 8, str(n_markers)]
            row += ["Missing", "", "", ""] * n_markers
        lines.append(",".join(row))
    return "\n".join(lines) + "\n"


def calibration_json(rig: StereoRig, rms_px: float) -> dict[str, Any]:
    """The stereo calibration in OpenCV FileStorage JSON (formats.md §3)."""
    return {
        "format_version": 1,
        "units": "mm",
        "image_width": rig.width,
        "image_height": rig.height,
        "K1": matrix_node(rig.K1),
        "D1": matrix_node(rig.D1.reshape(1, -1)),
        "K2": matrix_node(rig.K2),
        "D2": matrix_node(rig.D2.reshape(1, -1)),
        "R": matrix_node(rig.R),
        "T": matrix_node(rig.T.reshape(3, 1)),
        "rectified": False,
        "source": "tptraj.sim",
        "rms_px": rms_px,
    }


def camera_to_world_json(rig: StereoRig) -> dict[str, Any]:
    return {
        "T_world_cam": matrix_node(rig.T_world_cam),
        "units": "mm",
        "method": "simulated (exact)",
        "residual_mm": 0.0,
    }


def templates_json(templates: dict[str, Template], rotation: FloatArray) -> dict[str, Any]:
    """templates.json: marker positions (mm) in each object's frame, i.e. the template points
    (M, 3) rotated by `rotation` (3, 3) from the planning frame into the object frame."""
    return {
        "units": "mm",
        "templates": {
            kind: {
                name: [round(float(v), 6) for v in rotation @ p]
                for name, p in zip(t.names, t.points, strict=True)
            }
            for kind, t in sorted(templates.items())
        },
    }


def gripper_tool_json(T_tool_tip: FloatArray) -> dict[str, Any]:
    return {
        "units": "mm",
        "tool": TOOL_NAME,
        "serial": TOOL_SERIAL,
        "T_tool_tip": matrix_node(T_tool_tip),
    }


def demos_csv(rows: Sequence[tuple[str, str, dict[str, str], str]]) -> str:
    """demos.csv: demo_id, task, individuals (`instance=type;...`), notes."""
    lines = ["demo_id,task,individuals,notes"]
    for demo_id, task, individuals, notes in rows:
        pairs = ";".join(f"{k}={v}" for k, v in individuals.items())
        lines.append(f"{demo_id},{task},{pairs},{notes}")
    return "\n".join(lines) + "\n"


def write_text(path: Path, text: str) -> None:
    def write(handle: IO[str]) -> None:
        handle.write(text)

    write_text_atomic(path, write)


def write_session_json(session_dir: Path, files: dict[str, dict[str, Any]]) -> None:
    for name, obj in files.items():
        write_json(obj, session_dir / name)
