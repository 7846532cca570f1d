"""reports/simulate.png: a few demos per task in top and side views, with the objects."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from tptraj.geometry import AXES, quat_rotate
from tptraj.io import write_figures
from tptraj.sim.lab import SimLab
from tptraj.sim.scene import TABLE_HALF, table_to_world
from tptraj.sim.tasks import STICK_MM

COLOURS = plt.rcParams["axes.prop_cycle"].by_key()["color"]


def plot_lab(lab: SimLab, path: Path, up_axis: str = "y", per_task: int = 4) -> None:
    """Top view (the two horizontal world axes) and side view (long table axis vs up) of
    `per_task` demos per task: the gripper tip path (faulty demos dashed), its start (o) and
    end (x), and every object's markers at frame 0 (filled) and at the last frame (hollow)."""
    R_wt, centre = table_to_world(up_axis)
    names = "xyz"
    # world axis index of each table axis, and its sign
    idx = [int(np.argmax(np.abs(R_wt[:, k]))) for k in range(3)]
    up_i = AXES[up_axis.lstrip("+-")]
    tasks = list(dict.fromkeys(lab.truth["demos"]["task"]))
    fig, axes = plt.subplots(2, len(tasks), figsize=(5.2 * len(tasks), 9.0), squeeze=False)
    traj = lab.truth["trajectories"]
    markers = lab.truth["markers"]
    demos = lab.truth["demos"]
    for col, task in enumerate(tasks):
        rows = demos[demos["task"] == task]
        chosen = list(rows[~rows["faulty"]]["demo_id"][: per_task - 1]) + list(
            rows[rows["faulty"]]["demo_id"][:1]
        )
        top, side = axes[0, col], axes[1, col]
        for k, demo_id in enumerate(chosen):
            c = COLOURS[k % len(COLOURS)]
            tr = traj[traj["demo_id"] == demo_id]
            xyz = tr[["x", "y", "z"]].to_numpy()
            faulty = bool(rows[rows["demo_id"] == demo_id]["faulty"].iloc[0])
            style = "--" if faulty else "-"
            label = demo_id + (
                f" ({rows[rows['demo_id'] == demo_id]['fault_kind'].iloc[0]})" if faulty else ""
            )
            blade = xyz + quat_rotate(
                tr[["qx", "qy", "qz", "qw"]].to_numpy(), np.array([0.0, 0.0, STICK_MM])
            )
            for ax, (a, b) in ((top, (idx[0], idx[1])), (side, (idx[0], up_i))):
                ax.plot(xyz[:, a], xyz[:, b], style, color=c, lw=1.2, label=label)
                if task == "shoot":
                    ax.plot(blade[:, a], blade[:, b], ":", color=c, lw=0.9)
                ax.plot(xyz[0, a], xyz[0, b], "o", color=c, ms=5)
                ax.plot(xyz[-1, a], xyz[-1, b], "x", color=c, ms=7)
            mk = markers[markers["demo_id"] == demo_id]
            last = int(mk["frame"].max())
            for frame, fill in ((0, c), (last, "none")):
                pts = mk[mk["frame"] == frame][["xw", "yw", "zw"]].to_numpy()
                for ax, (a, b) in ((top, (idx[0], idx[1])), (side, (idx[0], up_i))):
                    ax.scatter(pts[:, a], pts[:, b], s=14, facecolors=fill, edgecolors=c, lw=0.8)
        corners = np.array(
            [
                [sx * TABLE_HALF[0], sy * TABLE_HALF[1], 0.0]
                for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1), (-1, -1))
            ]
        )
        table = corners @ R_wt.T + centre
        top.plot(table[:, idx[0]], table[:, idx[1]], color="0.6", lw=0.8)
        side.plot(table[:, idx[0]], table[:, up_i], color="0.6", lw=2.0)
        top.set_title(f"{task}: top view" + (" (dotted: stick blade)" if task == "shoot" else ""))
        side.set_title(f"{task}: side view")
        top.set_xlabel(f"world {names[idx[0]]} (mm)")
        top.set_ylabel(f"world {names[idx[1]]} (mm)")
        side.set_xlabel(f"world {names[idx[0]]} (mm)")
        side.set_ylabel(f"world {names[up_i]} (mm, up)")
        top.set_aspect("equal", adjustable="datalim")
        side.set_aspect("equal", adjustable="datalim")
        top.legend(fontsize=7, loc="best")
        for ax in (top, side):
            ax.grid(alpha=0.3)
    fig.suptitle(
        "simulated demos: gripper tip (o start, x end; dashed = faulty), object "
        "markers at the first (filled) and last (hollow) frame, table in grey",
        fontsize=10,
    )
    fig.tight_layout()
    path = Path(path)
    write_figures({path.name: fig}, path.parent, dpi=90)
