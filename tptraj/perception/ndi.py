"""NDI tracker readers (formats.md §4): the NDI Track CSV export (a), the NDI CAPI sample's
CSV (b) and the lab's LabVIEW `.txt` log (c).

Both return a `ToolTrack` in scalar-last quaternions. Non-OK states, sentinel values
(|v| > 1e20) and unseen tools (all zeros in the LabVIEW log) become gaps (`valid` false), never
a pose. Rejects raise `NdiFormatError` naming file, row (1-based line), column and expectation.
The rows keep the file's timing (`frame`, `time`); which row is which camera frame is
decided later (`tptraj.perception.poses.tracker_clock`, docs/architecture.md §2).
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np

from tptraj.geometry import FloatArray, quat_from_scalar_first
from tptraj.io import open_text, separator_problem

SENTINEL_ABS = 1e20
QUAT_NORM_TOL = 1e-3
KNOWN_STATES = frozenset(
    {"OK", "Missing", "Too Few Markers", "Disabled", "Partially Out of Volume", "Out of Volume"}
)
POSE_COLUMNS = ("Q0", "Qx", "Qy", "Qz", "Tx", "Ty", "Tz", "Error")
# the CAPI sample's TransformStatus::toString values; "Missing" replaces the status and the 8
# pose values of a missing transform ("Missing" plus 8 empty fields)
CAPI_STATES = frozenset(
    {
        "Enabled",
        "PartiallyOutOfVolume",
        "OutOfVolume",
        "TooFewMarkers",
        "Inteference",  # sic: NDI's spelling
        "BadTransformFit",
        "DataBufferLimit",
        "AlgorithmLimit",
        "FellBehind",
        "OutOfSynch",
        "ProcessingError",
        "ToolMissing",
        "TrackingNotEnabled",
        "ToolUnplugged",
        "Missing",
    }
)
CAPI_TOOL_COLUMNS = ("ToolInfo", "Frame#", "TransformStatus", *POSE_COLUMNS, "#Markers")


class NdiFormatError(ValueError):
    """A tracker file breaks a rule of formats.md §4."""


@dataclass(frozen=True)
class ToolTrack:
    """One tool's poses, one entry per file row.

    frame: (N,) tracker frame numbers; time: (N,) s (NaN when the file has none);
    p: (N, 3) mm; q: (N, 4) scalar-last (identity where invalid); valid: (N,) bool;
    error: (N,) RMS marker fit (mm, NaN where unknown); n_high_error: rows with Error > 1 mm.
    """

    path: str
    tool: str
    frame: np.ndarray
    time: FloatArray
    p: FloatArray
    q: FloatArray
    valid: np.ndarray
    error: FloatArray
    n_high_error: int


def _check_pose(
    path: str, rows: np.ndarray, q_wxyz: FloatArray, pos: FloatArray, valid: np.ndarray, col: str
) -> tuple[FloatArray, np.ndarray]:
    """Sentinels → invalid; zero or non-unit quaternions in valid rows → reject."""
    sentinel = (np.abs(q_wxyz) > SENTINEL_ABS).any(axis=1) | (np.abs(pos) > SENTINEL_ABS).any(
        axis=1
    )
    valid = valid & ~sentinel & np.isfinite(q_wxyz).all(axis=1) & np.isfinite(pos).all(axis=1)
    norm = np.linalg.norm(q_wxyz, axis=1)
    zero = valid & (norm == 0)
    if zero.any():
        r = int(np.flatnonzero(zero)[0])
        raise NdiFormatError(
            f"{path}: row {rows[r]} column {col}: a zero quaternion in an OK "
            "row (expected a unit quaternion)"
        )
    off = valid & (np.abs(norm - 1) > QUAT_NORM_TOL)
    if off.any():
        r = int(np.flatnonzero(off)[0])
        raise NdiFormatError(
            f"{path}: row {rows[r]} column {col}: quaternion norm "
            f"{norm[r]:.6f}, expected 1 ± {QUAT_NORM_TOL:g}"
        )
    q = np.tile([0.0, 0.0, 0.0, 1.0], (len(valid), 1))
    q[valid] = quat_from_scalar_first(q_wxyz[valid] / norm[valid, None])
    return q, valid


def _check_order(
    path: str, rows: np.ndarray, frame: np.ndarray, time: FloatArray, frame_col: str, time_col: str
) -> None:
    step = np.diff(frame)
    if (step <= 0).any():
        r = int(np.flatnonzero(step <= 0)[0]) + 1
        what = "duplicated" if step[r - 1] == 0 else "non-monotonic"
        raise NdiFormatError(
            f"{path}: row {rows[r]} column {frame_col}: frame numbers "
            f"{what} ({frame[r]} after {frame[r - 1]}; expected increasing)"
        )
    dt = np.diff(time)
    back = np.isfinite(dt) & (dt < 0)
    if back.any():
        r = int(np.flatnonzero(back)[0]) + 1
        raise NdiFormatError(
            f"{path}: row {rows[r]} column {time_col}: timestamp goes "
            f"backwards ({time[r]} after {time[r - 1]})"
        )


def _float(path: str, row: int, col: str, cell: str) -> float:
    try:
        return float(cell) if cell.strip() else np.nan
    except ValueError:
        raise NdiFormatError(
            f"{path}: row {row} column {col}: expected a number, got {cell!r}"
        ) from None


def _pick_tool(path: str, row: int, labels: list[str], tool: str | None, what: str) -> int:
    """Index of the one label containing `tool`; with one tool and no `tool`, that one."""
    if tool is None and len(labels) == 1:
        return 0
    hits = [b for b, label in enumerate(labels) if tool is not None and tool in label]
    if len(hits) != 1:
        raise NdiFormatError(
            f"{path}: row {row}: expected exactly one {what} contains {tool!r}, got {labels}"
        )
    return hits[0]


def _tool_count(path: str, row: int, cell: str, expected: int, col: str) -> int:
    try:
        count = int(cell)
    except ValueError:
        raise NdiFormatError(
            f"{path}: row {row} column {col}: expected the tool count, got {cell!r}"
        ) from None
    if count != expected:
        raise NdiFormatError(
            f"{path}: row {row} column {col}: tool count {count} disagrees "
            f"with the header's {expected} tool blocks"
        )
    return count


def _csv_track(
    path: str,
    label: str,
    rows: np.ndarray,
    frame: np.ndarray,
    time: FloatArray,
    vals: FloatArray,
    valid: np.ndarray,
    columns: tuple[str, str],
) -> ToolTrack:
    """The checked track of a CSV export; vals: (N, 8) Q0, Qx, Qy, Qz, Tx, Ty, Tz, Error;
    columns: the file's names of its frame and time columns, for the messages."""
    _check_order(path, rows, frame, time, *columns)
    q, valid = _check_pose(path, rows, vals[:, :4], vals[:, 4:7], valid, "Q0")
    pos = np.where(valid[:, None], vals[:, 4:7], np.nan)
    err = np.where(valid, vals[:, 7], np.nan)
    return ToolTrack(path, label, frame, time, pos, q, valid, err, int(np.sum(err > 1.0)))


def read_ndi_track_csv(path: str | Path, tool: str | None = None) -> ToolTrack:
    """NDI Track CSV export (formats.md §4a). Columns are located by header name; each tool
    block starts at a header cell beginning with 'Port'. `tool` picks the block whose port
    label contains it (required when there are several tools)."""
    p = str(path)
    with open_text(path) as handle:
        rows = [r for r in csv.reader(handle)]
    if not rows:
        raise NdiFormatError(f"{p}: row 1: empty file (expected an NDI Track header)")
    if problem := separator_problem(",".join(rows[0])):
        raise NdiFormatError(f"{p}: row 1: {problem}")
    header = [c.strip() for c in rows[0]]
    if not header or header[0] != "Tools":
        raise NdiFormatError(
            f"{p}: row 1 column 1: expected 'Tools', got {header[0] if header else ''!r}"
        )
    starts = [i for i, c in enumerate(header) if c.lower().startswith("port")]
    if not starts:
        raise NdiFormatError(f"{p}: row 1: required column 'Port' missing (no tool block)")
    blocks = []
    for b, s in enumerate(starts):
        end = starts[b + 1] if b + 1 < len(starts) else len(header)
        names = header[s:end]
        cols: dict[str, int] = {}
        for name in ("Frame", "Time [sec]", "State", *POSE_COLUMNS):
            if name in names:
                # the first hit: the tool's own State, not a marker's
                cols[name] = s + names.index(name)
        for name in ("Frame", "State", *POSE_COLUMNS):
            if name not in cols:
                raise NdiFormatError(
                    f"{p}: row 1: required column '{name}' missing in tool "
                    f"block {b + 1} (columns {s + 1}-{end})"
                )
        blocks.append((s, cols))
    data = [(i + 1, r) for i, r in enumerate(rows[1:], start=1) if any(c.strip() for c in r)]
    labels = [[r[s].strip() if s < len(r) else "" for s, _ in blocks] for _, r in data[:1]]
    first = labels[0] if labels else [header[s] for s, _ in blocks]
    pick = _pick_tool(p, 2, first, tool, "tool block whose port label")
    s, cols = blocks[pick]
    n = len(data)
    line = np.array([r for r, _ in data], dtype=np.int64)
    frame = np.zeros(n, np.int64)
    time = np.full(n, np.nan)
    vals = np.full((n, 8), np.nan)
    valid = np.zeros(n, bool)
    for i, (r, cells) in enumerate(data):
        # trailing empty cells are a CSV writer's habit; values past the header are not
        if len(cells) < len(header) or any(c.strip() for c in cells[len(header) :]):
            raise NdiFormatError(
                f"{p}: row {r}: {len(cells)} columns, expected the header's {len(header)}"
            )
        _tool_count(p, r, cells[0], len(blocks), "Tools")
        state = cells[cols["State"]].strip()
        if state not in KNOWN_STATES:
            raise NdiFormatError(
                f"{p}: row {r} column State: unknown state {state!r}, expected "
                f"one of {sorted(KNOWN_STATES)}"
            )
        try:
            frame[i] = int(cells[cols["Frame"]])
        except ValueError:
            raise NdiFormatError(
                f"{p}: row {r} column Frame: expected an integer, got {cells[cols['Frame']]!r}"
            ) from None
        if "Time [sec]" in cols:
            time[i] = _float(p, r, "Time [sec]", cells[cols["Time [sec]"]])
        valid[i] = state == "OK"
        if valid[i]:
            vals[i] = [_float(p, r, c, cells[cols[c]]) for c in POSE_COLUMNS]
    label = labels[0][pick] if labels else header[s]
    return _csv_track(p, label, line, frame, time, vals, valid, ("Frame", "Time [sec]"))


def read_ndi_capi_csv(path: str | Path, tool: str | None = None) -> ToolTrack:
    """NDI CAPI sample CSV (formats.md §4b): `#Tools`, then per tool `ToolInfo, Frame#,
    PortHandle, Face#, TransformStatus, Q0…Tz, Error, #Markers` and 4 fields (status, x, y, z)
    per marker. A row's marker count can differ from the header's (the header is written from
    the first row's), so each row is walked tool by tool from its own `#Markers`, and the tool
    fields are located by name within the first tool block of the header. `tool` picks the tool
    whose ToolInfo (`<tool id> s/n:<serial>`) contains it (required when there are several).
    Only `Enabled` transforms are poses, as only `OK` is in a Track CSV; timestamps come from
    `timespec_s` + `timespec_ns` columns where a recorder added them, else NaN. Older samples
    write a missing transform without its Face# (`…,Port:1,Missing,,,,,,,,`), which is read too."""
    p = str(path)
    with open_text(path) as handle:
        rows = [r for r in csv.reader(handle)]
    if rows and (problem := separator_problem(",".join(rows[0]))):
        raise NdiFormatError(f"{p}: row 1: {problem}")
    header = [c.strip() for c in rows[0]] if rows else []
    if not header or header[0] != "#Tools":
        raise NdiFormatError(
            f"{p}: row 1 column 1: expected '#Tools', got {header[0] if header else ''!r}"
        )
    starts = [i for i, c in enumerate(header) if c == "ToolInfo"]
    if not starts:
        raise NdiFormatError(f"{p}: row 1: required column 'ToolInfo' missing (no tool block)")
    first = header[starts[0] :]
    if "#Markers" not in first:
        raise NdiFormatError(f"{p}: row 1: required column '#Markers' missing in tool block 1")
    fields = first[: first.index("#Markers") + 1]  # one tool's fields before its markers
    absent = [name for name in CAPI_TOOL_COLUMNS if name not in fields]
    if absent:
        raise NdiFormatError(f"{p}: row 1: required column '{absent[0]}' missing in tool block 1")
    at = {name: fields.index(name) for name in fields}
    stamped = "timespec_s" in at and "timespec_ns" in at
    data = [(i + 1, r) for i, r in enumerate(rows[1:], start=1) if any(c.strip() for c in r)]
    n = len(data)
    line = np.array([r for r, _ in data], dtype=np.int64)
    frame = np.zeros(n, np.int64)
    time = np.full(n, np.nan)
    vals = np.full((n, 8), np.nan)
    valid = np.zeros(n, bool)
    pick, label = 0, ""
    for i, (r, cells) in enumerate(data):
        count = _tool_count(p, r, cells[0], len(starts), "#Tools")
        blocks, column = [], 1
        for b in range(count):
            width = len(fields)
            block = [c.strip() for c in cells[column : column + width]]
            if "Face#" in at and len(block) == width and block[at["Face#"]] == "Missing":
                # older samples write a missing transform without its Face#: one field fewer
                width -= 1
                face = at["Face#"]
                block = [*block[:face], "", *block[face:width]]
            markers = block[at["#Markers"]] if len(block) == len(fields) else ""
            if not markers.isdigit():
                raise NdiFormatError(
                    f"{p}: row {r} column {column + width}: expected tool {b + 1}'s "
                    f"#Markers (an integer) after its {width - 1} fields, got {markers!r}"
                )
            blocks.append(block)
            column += width + 4 * int(markers)
        if column > len(cells) or any(c.strip() for c in cells[column:]):
            raise NdiFormatError(
                f"{p}: row {r}: {len(cells)} columns, expected {column} from its tool count and "
                "marker counts"
            )
        if i == 0:
            labels = [blk[at["ToolInfo"]] for blk in blocks]
            pick = _pick_tool(p, r, labels, tool, "tool whose ToolInfo")
            label = labels[pick]
        block = blocks[pick]
        state = block[at["TransformStatus"]]
        if state not in CAPI_STATES:
            raise NdiFormatError(
                f"{p}: row {r} column TransformStatus: unknown status {state!r}, expected one "
                f"of {sorted(CAPI_STATES)}"
            )
        cell = block[at["Frame#"]]
        if not cell.isdigit():
            raise NdiFormatError(f"{p}: row {r} column Frame#: expected an integer, got {cell!r}")
        frame[i] = int(cell)
        if stamped:
            seconds, nanos = (_float(p, r, c, block[at[c]]) for c in ("timespec_s", "timespec_ns"))
            time[i] = seconds + 1e-9 * nanos
        valid[i] = state == "Enabled"
        if valid[i]:
            vals[i] = [_float(p, r, c, block[at[c]]) for c in POSE_COLUMNS]
    return _csv_track(p, label, line, frame, time, vals, valid, ("Frame#", "timespec_s"))


_LABVIEW_TOOL = re.compile(r"^Tool\s+(\d+)\s*:(.*)$")
_LABVIEW_BOTH = "Both Rigid bodies out of volume?"


def _labview_time(path: str, row: int, cell: str) -> float:
    try:
        return datetime.strptime(cell.strip(), "%Y-%m-%d-%H-%M-%S.%f").timestamp()
    except ValueError:
        raise NdiFormatError(
            f"{path}: row {row} column 2: expected a timestamp "
            f"YYYY-MM-DD-HH-MM-SS.ffffff, got {cell.strip()!r}"
        ) from None


def read_labview_txt(path: str | Path, tool: str) -> ToolTrack:
    """The lab's LabVIEW NDI log (formats.md §4c): 6 header lines, then
    `Frame n, ts, Tool  1, tx,ty,tz,q0,qx,qy,qz, Tool 2, …` or `Frame n, ts, Both Rigid bodies
    out of volume?`. `tool` is matched against the header's `Tool k :<rom path>` lines (e.g.
    '8700449') or is the tool number ('1', '2')."""
    p = str(path)
    with open_text(path) as handle:
        lines = handle.read().splitlines()
    roms: dict[int, str] = {}
    for r, text in enumerate(lines[:2], start=1):
        m = _LABVIEW_TOOL.match(text.strip())
        # line r must name tool r: the data lines' `Tool 1` / `Tool 2` columns follow that order
        if not m or int(m.group(1)) != r:
            raise NdiFormatError(
                f"{p}: row {r}: expected 'Tool {r} :<rom file>', got {text.strip()!r:.60}"
            )
        roms[int(m.group(1))] = m.group(2).strip()
    if len(lines) < 6 or not lines[4].startswith("Measurement Completed") or lines[5].strip():
        raise NdiFormatError(
            f"{p}: rows 1-6: expected the 6-line LabVIEW header ending with "
            "'Measurement Completed …' and a blank line"
        )
    hits = [k for k, rom in roms.items() if tool == str(k) or tool in rom]
    if len(hits) != 1:
        raise NdiFormatError(
            f"{p}: rows 1-2: expected exactly one tool matching {tool!r}, got {roms}"
        )
    k = hits[0]
    data = [(r, t) for r, t in enumerate(lines[6:], start=7) if t.strip()]
    n = len(data)
    line = np.array([r for r, _ in data], dtype=np.int64)
    frame = np.zeros(n, np.int64)
    time = np.zeros(n)
    vals = np.zeros((n, 7))
    valid = np.zeros(n, bool)
    for i, (r, text) in enumerate(data):
        cells = [c.strip() for c in text.split(",")]
        m = re.fullmatch(r"Frame\s+(\d+)", cells[0])
        if not m or len(cells) < 3:
            raise NdiFormatError(
                f"{p}: row {r} column 1: expected 'Frame <n>, <timestamp>, …', "
                f"got {text.strip()!r:.60}"
            )
        frame[i] = int(m.group(1))
        time[i] = _labview_time(p, r, cells[1])
        if len(cells) == 3 and cells[2] == _LABVIEW_BOTH:
            continue
        if (
            len(cells) != 18
            or not re.fullmatch(r"Tool\s+1", cells[2])
            or not re.fullmatch(r"Tool\s+2", cells[10])
        ):
            raise NdiFormatError(
                f"{p}: row {r}: expected 18 fields 'Frame, ts, Tool 1, 7 "
                f"values, Tool 2, 7 values' or '{_LABVIEW_BOTH}', got "
                f"{len(cells)} fields"
            )
        first = 3 if k == 1 else 11
        vals[i] = [_float(p, r, str(first + j + 1), cells[first + j]) for j in range(7)]
        # an unseen tool is written as all zeros
        valid[i] = bool(np.any(vals[i] != 0))
    _check_order(p, line, frame, time, "1", "2")
    q, valid = _check_pose(p, line, vals[:, 3:7], vals[:, :3], valid, str(3 + (k - 1) * 8 + 4))
    pos = np.where(valid[:, None], vals[:, :3], np.nan)
    return ToolTrack(p, roms[k], frame, time, pos, q, valid, np.full(n, np.nan), 0)


def read_tracker(path: str | Path, tool: str) -> ToolTrack:
    """Dispatch on the file: `.txt` → LabVIEW log; a first cell `#Tools` → CAPI sample CSV;
    otherwise NDI Track CSV (whose reader names what it expected)."""
    if Path(path).suffix.lower() == ".txt":
        return read_labview_txt(path, tool)
    with open_text(path) as handle:
        capi = handle.readline().startswith("#Tools")
    return read_ndi_capi_csv(path, tool) if capi else read_ndi_track_csv(path, tool)
