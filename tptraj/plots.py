"""Evaluation figures (matplotlib, Agg backend); functions return Figures, the stage saves them.

- `prediction_figure`: predicted vs ground-truth x, y, z over steps for a few test demos of
  one task, one row per model (thesis Fig. 4.3–4.5).
- `correlation_figure`: gripper position vs each object's initial position at the grasp step
  and at the goal step (thesis Fig. 4.1–4.2), with Pearson r per axis. The grasp step of an
  object is the step where the demos' median gripper–object distance is smallest (no grasp
  annotation exists); the goal step is the last step.
- `ade_figure`: per-model ADE bars (± std) for every task.
- `request_figure`: `tptraj.predict --plot`'s check of predictions for new scenes before a
  robot runs them: per scene, the top view with its objects and x, y, z over time, each over
  the task's training demos.

Margins and gaps are fixed in inches (`place_grid`), wide enough for 5-digit tick labels, and
not measured: `tight_layout` measures by drawing every axes once more (~40 % of the figures'
time in `evaluate`, 24 axes each), and it left the suptitle over the column titles.
"""

from __future__ import annotations

from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from tptraj.data import DemoSet

XYZ = ["x", "y", "z"]
# (right, up) of the picture seen from above, for each vertical axis: right x up = vertical,
# so the top view is not mirrored
TOP_VIEW = {
    "x": ("y", "z"),
    "y": ("z", "x"),
    "z": ("x", "y"),
    "-x": ("z", "y"),
    "-y": ("x", "z"),
    "-z": ("y", "x"),
}


def place_grid(
    fig: Figure,
    title: str,
    *,
    left: float,
    right: float,
    top: float,
    bottom: float,
    wgap: float = 0.0,
    hgap: float = 0.0,
) -> None:
    """Lay out a figure's subplot grid by its margins and the gaps between axes, in inches,
    and write `title` (one line, 12 pt) at the top of the top margin."""
    width, height = fig.get_size_inches()
    spec = fig.axes[0].get_subplotspec()
    assert spec is not None
    n_rows, n_cols = spec.get_gridspec().get_geometry()
    axes_width = (width - left - right - (n_cols - 1) * wgap) / n_cols
    axes_height = (height - top - bottom - (n_rows - 1) * hgap) / n_rows
    if axes_width <= 0 or axes_height <= 0:
        raise ValueError(
            f"figure {width:.1f} x {height:.1f} in: no room for {n_rows} x {n_cols} axes "
            f"with margins l {left} r {right} t {top} b {bottom}, gaps {wgap} / {hgap} in"
        )
    fig.subplots_adjust(
        left=left / width,
        right=1 - right / width,
        top=1 - top / height,
        bottom=bottom / height,
        wspace=wgap / axes_width,
        hspace=hgap / axes_height,
    )
    if title:
        fig.suptitle(title, y=1 - 0.08 / height, va="top", fontsize=12)


def prediction_figure(
    predictions: pd.DataFrame, truth: DemoSet, task: str, demo_ids: list[str]
) -> Figure:
    """predictions: rows of every model (column `model`), world mm; truth: world DemoSet."""
    assert truth.trajectories is not None
    models = list(dict.fromkeys(predictions["model"]))
    fig, axes = plt.subplots(
        len(models), 3, figsize=(11, 2.2 * len(models) + 0.6), squeeze=False, sharex=True
    )
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    true = truth.trajectories[truth.trajectories["demo_id"].isin(demo_ids)]
    for r, name in enumerate(models):
        pred = predictions[(predictions["model"] == name) & predictions["demo_id"].isin(demo_ids)]
        for c, axis in enumerate(XYZ):
            ax = axes[r, c]
            for i, demo in enumerate(demo_ids):
                col = colours[i % len(colours)]
                t = true[true["demo_id"] == demo]
                p = pred[pred["demo_id"] == demo]
                ax.plot(t["step"], t[axis], color=col, lw=1.5, label=f"{demo} truth")
                ax.plot(p["step"], p[axis], color=col, lw=1.2, ls="--", label=f"{demo} pred")
            if r == 0:
                ax.set_title(f"{axis} (mm)")
            if c == 0:
                ax.set_ylabel(name)
    for ax in axes[-1]:
        ax.set_xlabel("step")
    axes[0, 0].legend(fontsize=6, loc="best")
    title = f"{task}: prediction (dashed) vs ground truth (solid), test demos"
    # left: the model's name and 5-digit tick labels; top: the title, then the column titles
    place_grid(fig, title, left=1.05, right=0.3, top=0.75, bottom=0.5, wgap=0.75, hgap=0.15)
    return fig


def grasp_step(poses: np.ndarray, centres: np.ndarray) -> int:
    """The step where the demos' median gripper-object distance is smallest (see module doc).
    poses: (N, T, >= 3) gripper poses; centres: (N, 3) the object's initial positions."""
    dist = np.linalg.norm(poses[:, :, :3] - centres[:, None, :], axis=-1)  # (N, T)
    return int(np.argmin(np.median(dist, axis=0)))


def correlation_figure(demos: DemoSet, task: str) -> Figure:
    """Scatter of gripper vs object coordinates at grasp and goal steps, per object and axis."""
    sub = demos.task(task)
    objects = sorted(
        set.intersection(*sub.scenes.groupby("demo_id")["individual"].apply(set).tolist())
    )
    poses = sub.trajectory_array()  # (N, T, 7)
    fig, axes = plt.subplots(
        2 * len(objects), 3, figsize=(10, 5.2 * len(objects) + 0.6), squeeze=False
    )
    for k, obj in enumerate(objects):
        table = sub.scenes[sub.scenes["individual"] == obj].set_index("demo_id")
        centres = table.loc[sub.demo_ids, XYZ].to_numpy(np.float64)  # (N, 3)
        steps = {"grasp": grasp_step(poses, centres), "goal": poses.shape[1] - 1}
        for r, (kind, step) in enumerate(steps.items(), start=2 * k):
            for c, axis in enumerate(XYZ):
                ax = axes[r, c]
                o, g = centres[:, c], poses[:, step, c]
                ax.scatter(o, g, s=10)
                # at most 5 x ticks: a 2.4 in wide axes fits five 7-character labels
                ax.xaxis.set_major_locator(MaxNLocator(nbins=4))
                ax.tick_params(labelsize=8)
                corr = np.corrcoef(o, g)[0, 1] if np.std(o) > 0 and np.std(g) > 0 else np.nan
                r_text = f"r = {corr:.2f}" if np.isfinite(corr) else "r n/a (constant)"
                ax.set_title(f"{obj} {axis}, {kind} step {step}: {r_text}", fontsize=8)
                ax.set_xlabel(f"object {axis} (mm)", fontsize=7)
                ax.set_ylabel(f"gripper {axis} (mm)", fontsize=7)
    title = f"{task}: gripper vs object position ({len(sub)} demos)"
    # every axes has its own title above it and axis labels below and left of it
    place_grid(fig, title, left=0.9, right=0.35, top=0.6, bottom=0.5, wgap=0.9, hgap=0.75)
    return fig


def ade_figure(table: pd.DataFrame) -> Figure:
    """Grouped bars: x = task (and "all"), one bar per model, error bars = std over demos.
    table: `tptraj.metrics.ade_table` output."""
    tasks = list(dict.fromkeys(table["task"]))
    models = list(dict.fromkeys(table["model"]))
    fig, ax = plt.subplots(figsize=(max(6.0, 1.4 * len(tasks) * max(len(models), 1) / 3), 4))
    width = 0.8 / max(len(models), 1)
    x = np.arange(len(tasks))
    for i, name in enumerate(models):
        sub = table[table["model"] == name].set_index("task").reindex(tasks)
        ax.bar(
            x + i * width - 0.4 + width / 2,
            sub["ade_mm"],
            width,
            yerr=sub["ade_mm_std"],
            label=name,
            capsize=2,
        )
    ax.set_xticks(x, tasks)
    ax.set_ylabel("ADE (mm)")
    ax.set_title("test ADE per model and task (± std over demos)")
    ax.legend(fontsize=7)
    place_grid(fig, "", left=0.9, right=0.15, top=0.4, bottom=0.45)
    return fig


def evaluation_figures(
    predictions: pd.DataFrame,
    truth_test: DemoSet,
    all_demos: DemoSet,
    table: pd.DataFrame,
    n_demos: int,
    rng: np.random.Generator,
) -> dict[str, Any]:
    """Every evaluation figure by file name: predictions_<task>.png (n_demos random test
    demos), correlation_<task>.png (all aligned demos), ade.png."""
    out: dict[str, Any] = {"ade.png": ade_figure(table)}
    for task in truth_test.tasks:
        ids = truth_test.task(task).demo_ids
        pick = sorted(rng.choice(ids, size=min(n_demos, len(ids)), replace=False).tolist())
        out[f"predictions_{task}.png"] = prediction_figure(predictions, truth_test, task, pick)
    for task in all_demos.tasks:
        out[f"correlation_{task}.png"] = correlation_figure(all_demos, task)
    return out


def request_figure(
    predicted: pd.DataFrame, request: DemoSet, training: DemoSet | None, up_axis: str
) -> Figure:
    """One row per requested scene: the top view (looking down `up_axis`) of the predicted
    path, its start (circle) and end (square), and the scene's objects; then x, y, z over time.
    Grey: the training demos of the scene's task (their paths, and their objects in the top
    view), so that a path or an object outside what was taught shows.

    predicted: TrajectoryRow table of `request`'s scenes, world mm; request: world DemoSet
    without trajectories; training: world DemoSet with trajectories, or None (no context)."""
    right, up = TOP_VIEW[up_axis]
    scenes = request.demo_ids
    task_of = request.index.set_index("demo_id")["task"]
    fig, axes = plt.subplots(
        len(scenes),
        4,
        figsize=(14, 3.1 * len(scenes) + 0.6),
        squeeze=False,
        gridspec_kw={"width_ratios": [1.25, 1, 1, 1]},
    )
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for r, scene in enumerate(scenes):
        task = str(task_of[scene])
        path = predicted[predicted["demo_id"] == scene].sort_values("step")
        top = axes[r, 0]
        if training is not None:
            taught = training.task(task)
            assert taught.trajectories is not None
            # gids name the lines for tests and in an SVG's element ids (unique, no spaces)
            for k, (_, rows) in enumerate(taught.trajectories.groupby("demo_id", sort=False)):
                top.plot(rows[right], rows[up], color="0.75", lw=0.6, gid=f"training_{r}_{k}")
                for c, axis in enumerate(XYZ, start=1):
                    axes[r, c].plot(rows["t"], rows[axis], color="0.75", lw=0.6)
            top.scatter(taught.scenes[right], taught.scenes[up], s=6, color="0.6", zorder=2)
        top.plot(path[right], path[up], color="k", lw=1.6, gid=f"predicted_{r}_0", zorder=3)
        top.plot(path[right].iloc[:1], path[up].iloc[:1], "ko", ms=5, zorder=4)
        top.plot(path[right].iloc[-1:], path[up].iloc[-1:], "ks", ms=5, zorder=4)
        objects = request.scenes[request.scenes["demo_id"] == scene]
        for k, (_, obj) in enumerate(objects.iterrows()):
            top.scatter(
                obj[right],
                obj[up],
                s=40,
                marker="D",
                color=colours[k % len(colours)],
                edgecolor="k",
                zorder=5,
                label=f"{obj['individual']} ({obj['object_type']})",
            )
        top.set_aspect("equal", adjustable="datalim")
        top.xaxis.set_major_locator(MaxNLocator(nbins=4))
        top.set_title(f"{scene} ({task}): from above", fontsize=9)
        top.set_xlabel(f"{right} (mm)", fontsize=8)
        top.set_ylabel(f"{up} (mm)", fontsize=8)
        top.legend(fontsize=6, loc="best")
        for c, axis in enumerate(XYZ, start=1):
            ax = axes[r, c]
            ax.plot(path["t"], path[axis], color="k", lw=1.6, gid=f"predicted_{r}_{c}")
            ax.set_title(f"{axis} (mm)", fontsize=9)
            ax.set_xlabel("t (s)", fontsize=8)
        for ax in axes[r]:
            ax.tick_params(labelsize=8)
    title = "predicted (black) for each scene, over the training demos of its task (grey)"
    if training is None:
        title = "predicted trajectories (no training data to compare with)"
    place_grid(fig, title, left=0.9, right=0.3, top=0.6, bottom=0.5, wgap=0.8, hgap=0.85)
    return fig
