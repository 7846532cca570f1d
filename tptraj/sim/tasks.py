"""The three thesis tasks as random object layouts plus gripper via-points relative to them.

Everything here is in the table frame (see `tptraj.sim.scene`); a plan is turned into a
motion by `tptraj.sim.motion` and into world coordinates by `tptraj.sim.lab`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from tptraj.geometry import FloatArray, quat_about_axis, quat_multiply, quat_rotate
from tptraj.sim.scene import (
    TABLE_HALF,
    axes_quat,
    grasp_point,
    horizontal,
    side_grasp,
    templates,
    top_down,
    yaw_quat,
)

UP = np.array([0.0, 0.0, 1.0])
HOME = np.array([-330.0, 170.0, 260.0])
STICK_MM = 260.0  # gripper tip -> stick blade, along the tip's z axis
STICK_LEAN = np.deg2rad(25.0)
PUCK_CONTACT_MM = 45.0


@dataclass
class PlacedObject:
    individual: str
    object_type: str
    pos: FloatArray  # (3,) marker-centroid position, table frame
    yaw: float


@dataclass
class Attachment:
    """An object rigidly held from via-point `grasp_via` to via-point `release_via`; after
    release it stays put, or drops to centroid height `drop_z` (a teabag into its cup)."""

    individual: str
    grasp_via: int
    release_via: int
    drop_z: float | None = None


@dataclass
class Push:
    """An object pushed along `direction` by the stick blade during segment `segment`."""

    individual: str
    segment: int
    direction: FloatArray  # (3,) horizontal unit vector


@dataclass
class TaskPlan:
    objects: list[PlacedObject]
    via_pos: FloatArray  # (K+1, 3) gripper tip
    via_quat: FloatArray  # (K+1, 4)
    canonical: FloatArray  # (K,) canonical segment durations (s)
    mode: str = "none"
    attachments: list[Attachment] = field(default_factory=list)
    pushes: list[Push] = field(default_factory=list)


def _z(height: float) -> FloatArray:
    """The table-frame vector (3,) `height` mm straight up."""
    return np.array([0.0, 0.0, height])


def _end_jitter(rng: np.random.Generator) -> FloatArray:
    """Where exactly a person stops after the task (3,): a uniform box of ±25 mm (±15 mm
    vertically), so the end points' spread is bounded on every axis, like the start's."""
    return rng.uniform([-25.0, -25.0, -15.0], [25.0, 25.0, 15.0])


def _uniform(rng: np.random.Generator, lo: tuple[float, ...], hi: tuple[float, ...]) -> FloatArray:
    return rng.uniform(np.asarray(lo), np.asarray(hi))


def _on_table(kind: str, xy: FloatArray) -> FloatArray:
    return np.array([xy[0], xy[1], templates()[kind].base_height])


def _object_point(obj: PlacedObject, local: FloatArray) -> FloatArray:
    return obj.pos + quat_rotate(yaw_quat(obj.yaw), local)


def start_pose(rng: np.random.Generator, jitter_mm: float, offset: FloatArray) -> FloatArray:
    """The demonstrator's start point (3,): HOME + a uniform box jitter (vertical half) + a
    fault offset (zero for clean demos)."""
    j = np.array([jitter_mm, jitter_mm, 0.5 * jitter_mm])
    return HOME + rng.uniform(-j, j) + offset


def _via(
    points: list[tuple[FloatArray, FloatArray, float]], start: FloatArray, q_start: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    pos = np.stack([start] + [p for p, _, _ in points])
    quat = np.stack([q_start] + [q for _, q, _ in points])
    return pos, quat, np.array([d for _, _, d in points])


def plan_pick_place(rng: np.random.Generator, start: FloatArray) -> TaskPlan:
    tpl = templates()
    teabag = PlacedObject(
        "teabag1",
        "teabag",
        _on_table("teabag", _uniform(rng, (-260, -150), (-60, 150))),
        float(rng.uniform(-np.pi / 3, np.pi / 3)),
    )
    cup = PlacedObject(
        "cup1",
        "cup",
        _on_table("cup", _uniform(rng, (110, -150), (300, 150))),
        float(rng.uniform(-np.pi, np.pi)),
    )
    g = _object_point(teabag, grasp_point("teabag"))
    q_grasp = top_down(teabag.yaw, float(rng.uniform(0.42, 0.65)))
    q_carry = top_down(teabag.yaw + rng.uniform(-0.6, 0.6), float(rng.uniform(-0.15, 0.15)))
    rim = cup.pos[2] + float(tpl["cup"].points[:, 2].max())
    above = np.array([cup.pos[0], cup.pos[1], 0.0])
    pos, quat, dur = _via(
        [
            (g + _z(120), q_grasp, 2.6),
            (g + _z(5), q_grasp, 1.4),
            (g + _z(5), q_grasp, 0.6),  # close the gripper
            (g + _z(170), q_grasp, 1.4),
            (above + _z(rim + 130), q_carry, 3.0),
            (above + _z(rim + 60), q_carry, 1.2),
            (above + _z(rim + 60), q_carry, 0.6),  # open the gripper
            (above + _z(rim + 180) + _end_jitter(rng), q_carry, 1.6),
        ],
        start,
        top_down(float(rng.uniform(-0.35, 0.35))),
    )
    drop = cup.pos[2] - 20.0
    return TaskPlan(
        [teabag, cup], pos, quat, dur, attachments=[Attachment("teabag1", 3, 7, drop_z=drop)]
    )


def plan_pour(rng: np.random.Generator, start: FloatArray) -> TaskPlan:
    tpl = templates()
    pitcher = PlacedObject(
        "pitcher1",
        "pitcher",
        _on_table("pitcher", _uniform(rng, (-260, -140), (-90, 140))),
        float(rng.uniform(-0.7, 0.7)),
    )
    cup = PlacedObject(
        "cup1",
        "cup",
        _on_table("cup", _uniform(rng, (120, -150), (300, 150))),
        float(rng.uniform(-np.pi, np.pi)),
    )
    g_local = grasp_point("pitcher")
    g = _object_point(pitcher, g_local)
    d = horizontal(quat_rotate(yaw_quat(pitcher.yaw), np.array([1.0, 0.0, 0.0])))
    q_side = side_grasp(d)
    lift = g + _z(130)
    h = horizontal(cup.pos - lift)
    rim = cup.pos[2] + float(tpl["cup"].points[:, 2].max())
    q_pour = side_grasp(h)
    pour = np.array([cup.pos[0], cup.pos[1], 0.0]) - h * 180.0 + _z(rim + 110)
    tilt = float(rng.uniform(np.deg2rad(75), np.deg2rad(95)))
    q_tilt = quat_multiply(quat_about_axis(np.cross(UP, h), tilt), q_pour)
    # set the pitcher down beside the cup: while held, its local x axis follows the tip's
    # approach axis (h from the pour pose on), so its centre sits at a fixed offset
    centre_from_tip = -quat_rotate(yaw_quat(float(np.arctan2(h[1], h[0]))), g_local)
    spot = _set_down_spot(rng, cup.pos)
    place = np.array([spot[0], spot[1], pitcher.pos[2]]) - centre_from_tip
    pos, quat, dur = _via(
        [
            (g - d * 110.0, q_side, 2.4),
            (g, q_side, 1.2),
            (g, q_side, 0.5),  # close
            (lift, q_side, 1.2),
            (pour, q_pour, 2.6),
            (pour, q_tilt, 1.6),  # tilt to pour
            (pour, q_tilt, 1.4),  # hold
            (pour, q_pour, 1.4),  # un-tilt
            (place + _z(60), q_pour, 2.0),
            (place, q_pour, 1.0),
            (place, q_pour, 0.5),  # open
            (place - h * 100.0 + _z(80) + _end_jitter(rng), q_pour, 1.2),
        ],
        start,
        top_down(float(rng.uniform(-0.35, 0.35))),
    )
    return TaskPlan([pitcher, cup], pos, quat, dur, attachments=[Attachment("pitcher1", 3, 11)])


def _set_down_spot(rng: np.random.Generator, cup: FloatArray) -> FloatArray:
    """A random spot 170-230 mm beside the cup that stays on the visible table."""
    for _ in range(200):
        r = rng.uniform(170.0, 230.0)
        phi = rng.uniform(-np.pi, np.pi)
        spot = cup[:2] + r * np.array([np.cos(phi), np.sin(phi)])
        if abs(spot[0]) < TABLE_HALF[0] - 60 and abs(spot[1]) < TABLE_HALF[1] - 110:
            return spot
    raise RuntimeError(f"_set_down_spot: no free spot beside the cup at {cup[:2]}")


MODES = ("left", "centre", "right")
# The demonstrator approaches from the side the puck lies on (seen from the net's axis), so the
# mode is a function of the scene: a task-parameterised model can learn it, and a model that
# ignores the scene cannot.
MODE_LATERAL_MM = 45.0


def shoot_mode(puck: FloatArray, net: FloatArray) -> str:
    """'left' / 'centre' / 'right' from the puck's lateral offset to the net (table frame)."""
    lateral = float(puck[1] - net[1])
    if lateral > MODE_LATERAL_MM:
        return "left"
    if lateral < -MODE_LATERAL_MM:
        return "right"
    return "centre"


def plan_shoot(rng: np.random.Generator, start: FloatArray) -> TaskPlan:
    net = PlacedObject(
        "net1",
        "net",
        _on_table("net", _uniform(rng, (330, -30), (360, 30))),
        float(rng.uniform(-0.14, 0.14)),
    )
    puck = PlacedObject(
        "puck1",
        "puck",
        _on_table("puck", _uniform(rng, (-120, -140), (100, 140))),
        float(rng.uniform(-np.pi, np.pi)),
    )
    mode = shoot_mode(puck.pos, net.pos)
    mouth = _object_point(net, np.array([-20.0, 0.0, 0.0]))
    d = horizontal(mouth - puck.pos)
    lat = np.cross(UP, d)
    side = {"left": 1.0, "centre": 0.0, "right": -1.0}[mode]
    puck_floor = np.array([puck.pos[0], puck.pos[1], 0.0])
    reach = float(np.linalg.norm((mouth - puck.pos)[:2]))

    def stick(direction: FloatArray, lean: float = STICK_LEAN) -> FloatArray:
        # the stick (tip z axis) leans forward by `lean` from vertical
        z = -np.cos(lean) * UP + np.sin(lean) * direction
        return axes_quat(np.cross(UP, direction), z)

    def tip(blade: FloatArray, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        return blade - quat_rotate(q, np.array([0.0, 0.0, STICK_MM])), q

    swing = quat_rotate(yaw_quat(side * 0.45), d)
    q_aim = stick(d)
    q_back = stick(d, float(rng.uniform(0.0, 0.15)))
    q_follow = stick(d, float(rng.uniform(0.7, 0.85)))
    approach = puck_floor - d * (260.0 if side else 330.0) + lat * side * 230.0 + _z(90)
    strike_end = puck_floor + d * (reach - 130.0) + _z(15)
    points = [
        (*tip(approach, stick(swing)), 3.0),
        (*tip(puck_floor - d * 70.0 + _z(15), q_aim), 2.0),
        (*tip(puck_floor - d * 70.0 + _z(15), q_aim), 0.8),  # aim
        (*tip(puck_floor - d * 170.0 + _z(35), q_back), 1.0),  # back-swing
        (*tip(strike_end, q_follow), 1.0),  # strike
        (*tip(strike_end, q_follow), 0.8),
        (*tip(strike_end - d * 60.0 + _z(150) + _end_jitter(rng), q_aim), 1.4),
    ]
    q0 = stick(horizontal(np.array([1.0, rng.uniform(-0.3, 0.3), 0.0])))
    pos, quat, dur = _via(points, start, q0)
    return TaskPlan([puck, net], pos, quat, dur, mode=mode, pushes=[Push("puck1", 4, d)])


PLANNERS: dict[str, Callable[[np.random.Generator, FloatArray], TaskPlan]] = {
    "pick_place": plan_pick_place,
    "pour": plan_pour,
    "shoot": plan_shoot,
}
