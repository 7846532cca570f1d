"""OpenCV FileStorage JSON matrix nodes (formats.md §3), shared by the simulator's writer and
the calibration reader."""

from __future__ import annotations

from typing import Any

import numpy as np


def matrix_node(array: np.ndarray) -> dict[str, Any]:
    """`{"type_id": "opencv-matrix", "rows", "cols", "dt": "d", "data"}` for a 1-D or 2-D array
    (1-D arrays become one row; pass translation vectors as (3, 1))."""
    a = np.atleast_2d(np.asarray(array, dtype=np.float64))
    return {
        "type_id": "opencv-matrix",
        "rows": int(a.shape[0]),
        "cols": int(a.shape[1]),
        "dt": "d",
        "data": [float(v) for v in a.ravel()],
    }


def parse_matrix_node(node: Any, name: str, source: str) -> np.ndarray:
    """The (rows, cols) float64 array of a matrix node; errors name the file and node."""
    where = f"{source}: node '{name}'"
    if node is None:
        raise ValueError(f"{where}: missing (expected an opencv-matrix node)")
    if not isinstance(node, dict) or node.get("type_id") != "opencv-matrix":
        raise ValueError(f"{where}: expected type_id 'opencv-matrix', got {node!r:.80}")
    try:
        rows, cols, data = int(node["rows"]), int(node["cols"]), node["data"]
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"{where}: expected rows, cols and data ({err})") from err
    if node.get("dt", "d") not in ("d", "f"):
        raise ValueError(f"{where}: expected dt 'd' or 'f', got {node.get('dt')!r}")
    if not isinstance(data, list) or len(data) != rows * cols:
        n = len(data) if isinstance(data, list) else type(data).__name__
        raise ValueError(f"{where}: expected {rows}x{cols} = {rows * cols} values, got {n}")
    try:
        array = np.asarray(data, dtype=np.float64).reshape(rows, cols)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{where}: non-numeric data ({err})") from err
    if not np.all(np.isfinite(array)):
        bad = int(np.flatnonzero(~np.isfinite(array.ravel()))[0])
        raise ValueError(f"{where}: data[{bad}] is {array.ravel()[bad]} (expected finite)")
    return array
