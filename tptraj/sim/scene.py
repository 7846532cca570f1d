"""The lab's geometry: the table frame inside the tracker (world) frame, object templates and
the random object layouts of each task.

Planning happens in a *table frame* (x, y horizontal, z up, origin on the table surface at
its centre); `table_to_world` maps it into the world (= tracker) frame, whose vertical axis
is `scene.up_axis`. With up_axis "y" the table lies at y = −400 mm, x ∈ −2000…−1400 mm and
z ∈ −2050…−1250 mm, as in the thesis lab.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tptraj.geometry import AXES, FloatArray, matrix_to_quat, quat_about_axis

# Table extent in the table frame (mm): x along the 800 mm side, y along the 600 mm side.
TABLE_HALF = (400.0, 300.0)
TABLE_HEIGHT = -400.0
# World coordinates of the table centre on the two horizontal axes (thesis lab, up_axis y):
# the axis after the up axis (z for y-up) and the one after that (x for y-up).
TABLE_CENTRE_H = (-1650.0, -1700.0)

# Marker templates in the object frame (mm; z up, origin on the object's base). They are
# re-centred on the marker centroid (the object frame of templates.json and the truth).
_RAW_TEMPLATES: dict[str, dict[str, tuple[float, float, float]]] = {
    # a teabag hanging in a clip of its holder: tag, clip and bag markers
    "teabag": {
        "tag": (-55.0, 0.0, 35.0),
        "clip_l": (-10.0, 25.0, 45.0),
        "clip_r": (-10.0, -25.0, 45.0),
        "bag_top": (35.0, 0.0, 30.0),
        "bag_low": (55.0, 12.0, 8.0),
    },
    "cup": {
        "rim_front": (45.0, 0.0, 90.0),
        "rim_left": (-22.0, 39.0, 90.0),
        "rim_right": (-22.0, -39.0, 90.0),
        "handle": (80.0, 0.0, 60.0),
        "base": (-40.0, -12.0, 10.0),
    },
    "pitcher": {
        "spout": (0.0, -75.0, 195.0),
        "rim_back": (0.0, 55.0, 190.0),
        "rim_side": (50.0, 0.0, 190.0),
        "handle": (0.0, 95.0, 140.0),
        "body": (-55.0, 0.0, 80.0),
        "base": (40.0, -30.0, 15.0),
    },
    # a marker plate on the puck (the puck itself is 76 mm across)
    "puck": {
        "plate_front": (60.0, 0.0, 25.0),
        "plate_left": (-45.0, 45.0, 25.0),
        "plate_right": (-45.0, -45.0, 25.0),
        "mast": (10.0, 0.0, 45.0),
    },
    "net": {
        "post_l_top": (0.0, 150.0, 150.0),
        "post_l_low": (0.0, 150.0, 5.0),
        "post_r_top": (0.0, -150.0, 150.0),
        "post_r_low": (0.0, -150.0, 5.0),
        "bar_mid": (10.0, 0.0, 150.0),
        "back": (90.0, 20.0, 60.0),
    },
}

# Grasp points (object base frame, mm) and the horizontal approach direction (object frame)
_GRASP_POINT = {"teabag": (-10.0, 0.0, 45.0), "pitcher": (-62.0, 0.0, 95.0)}

TASK_OBJECTS: dict[str, tuple[tuple[str, str], ...]] = {
    "pick_place": (("teabag1", "teabag"), ("cup1", "cup")),
    "pour": (("pitcher1", "pitcher"), ("cup1", "cup")),
    "shoot": (("puck1", "puck"), ("net1", "net")),
}


@dataclass(frozen=True)
class Template:
    """Markers of one object type in its centroid frame."""

    names: tuple[str, ...]
    points: FloatArray  # (M, 3), centred on the marker centroid
    base_height: float  # height of the centroid above the object's base (mm)


def templates() -> dict[str, Template]:
    """Every object type's template, centred on its marker centroid."""
    out = {}
    for kind, markers in _RAW_TEMPLATES.items():
        # sorted names: the order of templates.json (written with sorted keys) and of the
        # bodyparts in the DLC files
        names = tuple(sorted(markers))
        raw = np.array([markers[name] for name in names])
        centroid = raw.mean(axis=0)
        out[kind] = Template(names, raw - centroid, float(centroid[2]))
    return out


def grasp_point(kind: str) -> FloatArray:
    """Grasp point (3,) of an object type in its centroid frame."""
    raw = np.array(list(_RAW_TEMPLATES[kind].values()))
    return np.asarray(_GRASP_POINT[kind]) - raw.mean(axis=0)


def table_to_world(up_axis: str) -> tuple[FloatArray, FloatArray]:
    """(R_world_table (3, 3), table centre in world (3,)) for a signed up axis name.

    The table frame's (x, y, z) map onto the world axes after the up axis, in cyclic order,
    so the frame is right-handed for every choice (y-up: table x = world z, table y = world x).
    """
    sign = -1.0 if up_axis.startswith("-") else 1.0
    i = AXES[up_axis.lstrip("+-")]
    e = np.eye(3)
    rot = np.stack([e[(i + 1) % 3], sign * e[(i + 2) % 3], sign * e[i]], axis=1)
    centre = np.zeros(3)
    centre[i] = TABLE_HEIGHT
    centre[(i + 1) % 3] = TABLE_CENTRE_H[0]
    centre[(i + 2) % 3] = TABLE_CENTRE_H[1]
    return rot, centre


def yaw_quat(yaw: float | FloatArray) -> FloatArray:
    """Rotations (..., 4) about the table's z (up) axis."""
    return quat_about_axis(np.array([0.0, 0.0, 1.0]), np.asarray(yaw, dtype=np.float64))


def axes_quat(x_axis: FloatArray, z_axis: FloatArray) -> FloatArray:
    """Quaternion (4,) of the frame with the given z axis and x axis (orthogonalised against z)."""
    z = np.asarray(z_axis, dtype=np.float64)
    z = z / np.linalg.norm(z)
    x = np.asarray(x_axis, dtype=np.float64)
    x = x - (x @ z) * z
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    return matrix_to_quat(np.stack([x, y, z], axis=1))


def top_down(yaw: float, tilt: float = 0.0) -> FloatArray:
    """Gripper orientation (4,) pointing down, jaws along heading `yaw` (rad), the approach
    axis tilted by `tilt` (rad) toward the heading (a human rarely grasps exactly vertically)."""
    heading = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    z = np.sin(tilt) * heading - np.cos(tilt) * np.array([0.0, 0.0, 1.0])
    return axes_quat(heading, z)


def side_grasp(direction: FloatArray) -> FloatArray:
    """Gripper orientation (4,) approaching horizontally along `direction` (3,), x axis up."""
    return axes_quat(np.array([0.0, 0.0, 1.0]), direction)


def horizontal(v: FloatArray) -> FloatArray:
    """The unit horizontal part of a table-frame vector (3,)."""
    h = np.array([v[0], v[1], 0.0])
    return h / np.linalg.norm(h)
