"""Predict the gripper's trajectory for new arrangements of objects with a trained model.

    python -m tptraj.predict MODEL_DIR SCENES OUT [--steps N | --steps TASK=N ...] [--rate HZ]
                             [--plot FIGURE]

MODEL_DIR is a model as `train@<key>` saved it (`models/<key>/`; any method). SCENES is a CSV
or Parquet table of the new scenes' objects, one row per object (`schemas.requests.
SceneRequestRow`): `demo_id` (the scene's name), `task`, `individual`, `object_type`, the
initial pose `x, y, z` (world mm) and `qx, qy, qz, qw` (scalar last), and `has_orientation`
(both may be left out: `read_request`). OUT (.csv or .parquet) receives the predicted gripper
poses, one row per scene and step (`schemas.demos.TrajectoryRow`, world mm), written atomically.

Each trajectory has its task's length in the training data (`paths.normalised` of
./params.yaml, so run it from the project root): the DTW-aligned length every method was fitted
to, which the frame-based methods require. `--steps N` sets every task's length instead, and
`--steps TASK=N` (repeatable) one task's, the others keeping N or their training length.

`--rate HZ` resamples each predicted trajectory at a controller's rate (`resample_at_rate`:
splines through the model's steps, ending on the last pose), where `--steps` asks the model for
another number of steps.

`--plot FIGURE` (.png, .svg or .pdf) also draws the first MAX_PLOTTED scenes' predictions
over the training demos of their task (`tptraj.plots.request_figure`), to look at before a robot
runs them.

A refused request is reported in one line on stderr (exit status 1). Objects far outside the
training scenes (`far_from_training`: a table in metres) are predicted, with a warning, and so
are trajectories that move farther in one step than any training demo (`faster_than_training`:
a short --steps, or a model's orientation flipping between two steps).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Collection, Mapping
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, RotationSpline

from schemas.contract import (
    QUAT_COLUMNS,
    UNIT_QUAT_TOL,
    RowName,
    row_position,
    validate_frame,
)
from schemas.demos import IndexRow, SceneRow, TrajectoryRow
from schemas.params.base import PathsParams, SceneParams
from schemas.requests import QUAT_TOLERANCE, SceneRequestRow
from tptraj import io
from tptraj.cli import positive_float, positive_int, run_command
from tptraj.data import POSE, DemoSet, read_stats
from tptraj.geometry import quat_angle, quat_hemisphere_of, quat_normalise
from tptraj.models.frames import task_n_steps
from tptraj.models.protocol import load_model
from tptraj.plots import request_figure

PROG = "python -m tptraj.predict"
SCENE_ONLY = ["task"]  # request columns that describe the scene, not the object
QUAT = list(QUAT_COLUMNS)
IDENTITY = (0.0, 0.0, 0.0, 1.0)
MAX_PLOTTED = 6  # scenes in a --plot figure: one row of four axes each
PLOT_DPI = 100


def request_demos(
    objects: pd.DataFrame,
    steps: Mapping[str, int],
    source: str,
    row_name: RowName = row_position,
) -> DemoSet:
    """The request DemoSet (world units, no trajectories) of a SceneRequestRow table.

    objects: one row per object; every scene's rows must name one task. steps: task ->
    trajectory length in steps, for every task requested. source, row_name: the table's file
    and how to name its rows, for errors."""
    n_tasks = objects.groupby("demo_id", sort=False)["task"].nunique()
    mixed = [str(demo) for demo, n in n_tasks.items() if n > 1]
    if mixed:
        rows = np.flatnonzero((objects["demo_id"] == mixed[0]).to_numpy())
        names = sorted(set(objects["task"].iloc[rows]))
        raise ValueError(
            f"{source}: scene {mixed[0]!r} ({', '.join(row_name(int(r)) for r in rows)}) names "
            f"tasks {names} in column 'task' (expected one task per scene)"
        )
    objects = unit_quaternions(objects, source, row_name)
    task_of = dict(zip(objects["demo_id"].astype(str), objects["task"].astype(str), strict=True))
    unknown = sorted(set(task_of.values()) - set(steps))
    if unknown:
        raise ValueError(
            f"{source}: task {unknown[0]!r} has no trajectory length (known: {sorted(steps)}; "
            "pass --steps, or train on that task)"
        )
    ids = list(task_of)
    index = pd.DataFrame(
        {
            "demo_id": ids,
            "task": [task_of[d] for d in ids],
            "n_steps": [int(steps[task_of[d]]) for d in ids],
            "split": "unassigned",
            "source": "request",
            "source_demo": ids,
            "has_orientation": True,
        }
    )
    scenes = objects.drop(columns=SCENE_ONLY).assign(fit_rms_mm=0.0, n_markers=0, n_frames=0)
    scenes = scenes.reset_index(drop=True)
    validate_frame(index, IndexRow, f"{source} (as a demo index)")
    validate_frame(scenes, SceneRow, f"{source} (as scenes)", row_name)
    return DemoSet(index, scenes, None)


def read_request(
    path: Path, position_only: Collection[str] = frozenset()
) -> tuple[pd.DataFrame, RowName]:
    """The SceneRequestRow table at `path`, and how errors name its rows. The orientation
    columns may be left out: without `qx, qy, qz, qw` every object is position-only (the
    identity, `has_orientation` false); without `has_orientation` an object has an orientation
    where the quaternion columns are given, unless its type is in `position_only` (the types
    the training data has only without one), which a table may not mark true either: the
    model never learned it. An object whose four quaternion cells are blank is position-only
    too."""
    columns = io.user_table_columns(path, SceneRequestRow)
    given = [c for c in QUAT if c in columns]
    if given and len(given) < len(QUAT):
        raise ValueError(
            f"{path}: columns {given} without {[c for c in QUAT if c not in given]} "
            f"(expected all of {QUAT}, or none for position-only objects)"
        )
    defaults: dict[str, float | bool] = {"has_orientation": bool(given)}
    if not given:
        defaults.update(zip(QUAT, IDENTITY, strict=True))

    def blank_quaternions(table: pd.DataFrame, row_name: RowName) -> pd.DataFrame:
        return position_only_where_blank(table, "has_orientation" in columns, str(path), row_name)

    objects = io.read_user_table(path, SceneRequestRow, defaults, blank_quaternions)
    row_name = io.user_table_rows(path, len(objects))
    untrained = objects["object_type"].isin(list(position_only)).to_numpy()
    if "has_orientation" not in columns:
        objects = objects.assign(has_orientation=objects["has_orientation"] & ~untrained)
    oriented = objects["has_orientation"].to_numpy(bool)
    if not given and oriented.any():
        raise ValueError(
            f"{path}: column 'has_orientation' {row_name(int(np.argmax(oriented)))}: expected "
            f"false (the table has no quaternion columns {QUAT}), got true"
        )
    if (oriented & untrained).any():
        row = int(np.argmax(oriented & untrained))
        raise ValueError(
            f"{path}: column 'has_orientation' {row_name(row)}: expected false for object type "
            f"{objects['object_type'].iloc[row]!r}, which every training demo has position-only "
            "(the model never learned its orientation), got true"
        )
    return objects, row_name


def position_only_where_blank(
    table: pd.DataFrame, flag_given: bool, source: str, row_name: RowName
) -> pd.DataFrame:
    """`table` (as read, before its checks) with each row whose four quaternion cells are blank
    made position-only: the identity, and `has_orientation` false where the table leaves that
    column out (flag_given false). A row with some of the four blank, or one marked true with
    all four blank, is an error naming its row."""
    if not all(c in table.columns and pd.api.types.is_numeric_dtype(table[c]) for c in QUAT):
        return table  # a text cell: the table's checks name it
    blank = table[QUAT].isna().to_numpy()
    partly = np.flatnonzero(blank.any(axis=1) & ~blank.all(axis=1))
    if len(partly):
        row = int(partly[0])
        empty = [c for c, b in zip(QUAT, blank[row], strict=True) if b]
        raise ValueError(
            f"{source}: {row_name(row)}: columns {empty} blank and the other quaternion "
            f"columns given (expected all of {QUAT}, or all four blank for an object without "
            "orientation)"
        )
    none = np.asarray(blank.all(axis=1))
    if not none.any():
        return table
    if flag_given:
        marked = np.flatnonzero(none & (table["has_orientation"].to_numpy() == True))  # noqa: E712
        if len(marked):
            raise ValueError(
                f"{source}: column 'has_orientation' {row_name(int(marked[0]))}: expected false "
                f"(its quaternion columns {QUAT} are blank), got true"
            )
    else:
        table = table.assign(
            has_orientation=table["has_orientation"].where(pd.Series(~none, table.index), False)
        )
    quaternions = table[QUAT].to_numpy(np.float64, copy=True)
    quaternions[none] = IDENTITY
    return table.assign(**dict(zip(QUAT, quaternions.T, strict=True)))


def unit_quaternions(
    objects: pd.DataFrame, source: str, row_name: RowName = row_position
) -> pd.DataFrame:
    """`objects` with its rounded quaternions normalised; one farther than QUAT_TOLERANCE
    from unit norm is an error naming its row (a typo, not rounding). An object without an
    orientation gets the identity, whatever its columns hold (schemas.demos)."""
    q = objects[QUAT].to_numpy(np.float64, copy=True)
    q[~objects["has_orientation"].to_numpy(bool)] = IDENTITY
    norm = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(~(np.abs(norm - 1.0) <= QUAT_TOLERANCE))
    if len(bad):
        raise ValueError(
            f"{source}: columns {QUAT} {row_name(int(bad[0]))}: expected a unit quaternion "
            f"(norm within {QUAT_TOLERANCE} of 1), got norm {norm[bad[0]]:.6g}"
        )
    # only those off the artifacts' tolerance: a unit quaternion keeps its bits
    off = np.abs(norm - 1.0) > UNIT_QUAT_TOL
    q[off] = quat_normalise(q[off])
    return objects.assign(**dict(zip(QUAT, q.T, strict=True)))


def training_data_of_project() -> tuple[DemoSet, Path]:
    """The training data (normalised, with trajectories) of the project in the working
    directory, and its folder (`paths.normalised` of ./params.yaml)."""
    try:
        normalised = Path(io.load_params("paths", PathsParams).normalised)
        stats = read_stats(normalised / "stats.json")
        return DemoSet.read(normalised, stats), normalised
    except FileNotFoundError as err:
        raise FileNotFoundError(
            f"{err}; without --steps the trajectory lengths come from the training data "
            "(run from the project root after `dvc repro`, or pass --steps N)"
        ) from err


def training_lengths(demos: DemoSet, normalised: Path) -> dict[str, int]:
    """task -> n_steps of the training data `demos`, read from `normalised` (one length per
    task)."""
    try:
        return {str(t): task_n_steps(demos, t) for t in sorted(demos.index["task"].unique())}
    except ValueError as err:
        raise ValueError(f"{normalised}/index.parquet: {err} (or pass --steps)") from err


def recorded_train_split(training: DemoSet) -> DemoSet:
    """`training`'s recorded demos of the train split (normalised or world mm), in world mm:
    what the request checks compare a new scene and its prediction with."""
    train = training.split("train").to_world()
    return train.select(train.recorded_ids)


# A sanity check of units and typos, not a novelty detector: the rotation augmentation alone
# takes the synthetic lab's training objects up to 3.6 times as far as the recorded ones.
FAR_FACTOR = 5.0


def far_from_training(
    objects: pd.DataFrame, training: DemoSet, source: str, row_name: RowName = row_position
) -> list[str]:
    """One warning per task for the requested objects (world mm) farther from the centre of
    the task's recorded training objects than FAR_FACTOR times the farthest of those: a table
    in metres, or a dropped sign or digit, which every model would extrapolate to without a
    word. training: the project's demos (its train split is used), normalised or world mm."""
    # a task with one recorded object has no spread: the trajectories' scale stands in
    floor = training.stats.scale if training.stats is not None else 0.0
    train = recorded_train_split(training)
    task_of = train.index.set_index("demo_id")["task"]
    seen = train.scenes.assign(task=train.scenes["demo_id"].map(task_of))
    requested = objects[["x", "y", "z"]].to_numpy(np.float64)
    warnings = []
    for task in sorted(objects["task"].unique()):
        points = seen.loc[seen["task"] == task, ["x", "y", "z"]].to_numpy(np.float64)
        if not len(points):
            continue  # a task without training demos: request_demos names it
        centre = points.mean(axis=0)
        radius = max(float(np.linalg.norm(points - centre, axis=1).max()), floor)
        rows = np.flatnonzero((objects["task"] == task).to_numpy())
        distance = np.linalg.norm(requested[rows] - centre, axis=1)
        far = np.flatnonzero(distance > FAR_FACTOR * radius)
        if not len(far):
            continue
        where = int(rows[far[0]])
        first = objects.iloc[where]
        position = ", ".join(f"{v:.6g}" for v in first[["x", "y", "z"]])
        warnings.append(
            f"{source}: {len(far)} of the {len(rows)} objects of task {task!r} "
            f"{'lies' if len(far) == 1 else 'lie'} farther than {FAR_FACTOR:g} times the "
            f"farthest training object from their centre, e.g. {row_name(where)}: "
            f"{first['individual']!r} at ({position}) is {distance[far[0]]:.0f} mm from it "
            f"(the farthest training object: {radius:.0f} mm), so the prediction extrapolates "
            "(are the positions world mm?)"
        )
    return warnings


def largest_steps(trajectories: pd.DataFrame) -> pd.DataFrame:
    """Each demo's largest motion from one step to the next: one row per demo of
    `trajectories` (TrajectoryRow rows, world mm), in order of appearance, with `mm` and `deg`
    (the gripper's translation and rotation between two consecutive steps) and `step_mm`,
    `step_deg`, the steps where those start. A demo of one step has zeros."""
    rows = []
    for demo_id, steps in trajectories.groupby("demo_id", sort=False):
        pose = steps.sort_values("step")[POSE].to_numpy(np.float64)
        if len(pose) < 2:
            rows.append((demo_id, 0.0, 0, 0.0, 0))
            continue
        moved = np.linalg.norm(np.diff(pose[:, :3], axis=0), axis=1)
        turned = np.degrees(quat_angle(pose[:-1, 3:], pose[1:, 3:]))
        k, j = int(np.argmax(moved)), int(np.argmax(turned))
        rows.append((demo_id, float(moved[k]), k, float(turned[j]), j))
    return pd.DataFrame(rows, columns=["demo_id", "mm", "step_mm", "deg", "step_deg"])


# A check that the robot is not asked for a motion its demonstrators never made (a short
# --steps, a model gone wrong on an unusual scene), not a speed limit: the robot's own limits
# are its controller's. It compares steps, not seconds: every model learned the demos step by
# step (DTW-aligned, or phase-aligned as the assembly data, whose demos have each their own
# times, 0.1 to 2 s a step, while a model's t is step / rate), so a step of a prediction
# stands for a step of the demos. SPEED_FACTOR's measurement is in docs/architecture.md
# (predict): the true held-out demos reach 0.96 (synthetic lab) and 1.23 (assembly) of the
# largest train step, and the predictions that it flags turn 1.5 to 11 times as far.
SPEED_FACTOR = 1.5


def faster_than_training(
    predicted: pd.DataFrame, request: DemoSet, training: DemoSet, source: str
) -> list[str]:
    """One warning per task and kind of motion (translation, rotation) for the scenes of
    `request` whose prediction (TrajectoryRow rows, world mm) moves farther in one step,
    somewhere, than SPEED_FACTOR times the largest step of the task's recorded training demos
    (the project's demos, train split, with trajectories; normalised or world mm). Rotation is
    compared with the demos that have orientations only."""
    train = recorded_train_split(training)
    assert train.trajectories is not None, "faster_than_training: training without trajectories"
    seen = largest_steps(train.trajectories).set_index("demo_id")
    asked = largest_steps(predicted).set_index("demo_id")
    time_of = predicted.set_index(["demo_id", "step"])["t"]
    warnings = []
    for task in sorted(request.index["task"].unique()):
        demos = train.index.loc[train.index["task"] == task]
        scenes = request.index.loc[request.index["task"] == task, "demo_id"]
        kinds = [("mm", "step_mm", "translates", demos["demo_id"])]
        kinds.append(("deg", "step_deg", "turns", demos.loc[demos["has_orientation"], "demo_id"]))
        for column, at, what, ids in kinds:
            if not len(ids):  # no train demo (request_demos names the task) or none oriented
                continue
            largest = seen.loc[ids, column].to_numpy(np.float64)
            moved = asked.loc[scenes, column].to_numpy(np.float64)
            fast = np.flatnonzero(moved > SPEED_FACTOR * largest.max())
            if not len(fast):
                continue
            scene = str(scenes.iloc[int(fast[0])])
            step = int(asked.loc[scenes, at].to_numpy()[int(fast[0])])
            seconds = float(time_of[(scene, step + 1)] - time_of[(scene, step)])
            unit = "mm" if column == "mm" else "°"
            warnings.append(
                f"{source}: the predicted gripper of {len(fast)} of the {len(scenes)} scenes of "
                f"task {task!r} {what} farther in one step than {SPEED_FACTOR:g} times the "
                f"largest step of a training demo, e.g. scene {scene!r}: {moved[fast[0]]:.1f} "
                f"{unit} from step {step} to {step + 1} ({seconds:.3g} s; the largest training "
                f"step: {largest.max():.1f} {unit}, {str(ids.iloc[int(largest.argmax())])!r}); "
                "look at it (--plot) before a robot runs it"
            )
    return warnings


def position_only_types(demos: DemoSet) -> set[str]:
    """The object types that no scene of `demos` has an orientation for."""
    oriented = demos.scenes.groupby("object_type")["has_orientation"].any()
    return {str(t) for t, has in oriented.items() if not has}


def steps_spec(text: str) -> tuple[str | None, int]:
    """argparse `type=` for --steps: `N` (every task) or `TASK=N` (one task)."""
    task, sep, count = text.rpartition("=")
    if sep and not task:
        raise argparse.ArgumentTypeError(f"expected N or TASK=N, got {text!r}")
    return (task if sep else None), positive_int(count)


def requested_lengths(
    tasks: list[str], specs: list[tuple[str | None, int]], training: Callable[[], dict[str, int]]
) -> dict[str, int]:
    """task -> n_steps for each of `tasks`: its `TASK=N` spec, else the bare `N`, else its
    training length (`training()` is only called when some task needs it)."""
    per_task: dict[str, int] = {}
    every: int | None = None
    for task, count in specs:
        if task is None:
            if every is not None and every != count:
                raise ValueError(f"--steps: expected one N for every task, got {every} and {count}")
            every = count
        elif per_task.setdefault(task, count) != count:
            raise ValueError(
                f"--steps: task {task!r} given two lengths, {per_task[task]} and {count}"
            )
    unknown = sorted(set(per_task) - set(tasks))
    if unknown:
        raise ValueError(
            f"--steps: task {unknown[0]!r} is not requested by any scene (tasks: {sorted(tasks)})"
        )
    given = {t: n for t in tasks if (n := per_task.get(t, every)) is not None}
    # a task the training data lacks stays without a length: request_demos names it
    return {**training(), **given} if len(given) < len(tasks) else given


# a tick within this fraction of a tick of the last step is that step: the models' times are
# step / rate with the float noise of a measured rate (12.640000000000011 s)
TICK_TOLERANCE = 1e-6


def resample_at_rate(predicted: pd.DataFrame, rate_hz: float) -> pd.DataFrame:
    """`predicted` (TrajectoryRow rows, each demo's `t` strictly increasing) at a controller's
    rate: each demo at the times t0 + j / rate_hz, from its first step's t0 to the first tick
    at or after its last step, which gets the last step's pose (a fixed-rate controller ends on
    the predicted end pose, at most one tick late).

    Positions follow a cubic spline through the steps (not-a-knot, as `fill_gaps` fills a
    tracker gap) and rotations scipy's RotationSpline: both pass through every step with
    continuous velocity and acceleration, where straight lines and a slerp per step would make
    a robot's velocity jump at every step of the model (12.5 Hz on the lab). Between steps this
    is an interpolation; `--steps` asks the model itself for another length."""
    out = []
    for demo_id, steps in predicted.groupby("demo_id", sort=False):
        steps = steps.sort_values("step")
        t = steps["t"].to_numpy(np.float64)
        if len(t) > 1 and not (np.diff(t) > 0).all():
            bad = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
            raise ValueError(
                f"--rate: scene {demo_id!r}: expected times that increase with the step, got "
                f"t = {t[bad - 1]!r} then {t[bad]!r} at step {bad}"
            )
        pose = steps[POSE].to_numpy(np.float64)
        n_ticks = int(np.ceil((t[-1] - t[0]) * rate_hz - TICK_TOLERANCE)) + 1
        tick_t = t[0] + np.arange(n_ticks) / rate_hz
        at = np.minimum(tick_t, t[-1])
        if len(t) == 1:
            p, q = np.repeat(pose[:, :3], n_ticks, axis=0), np.repeat(pose[:, 3:], n_ticks, axis=0)
        else:
            p = CubicSpline(t, pose[:, :3], axis=0)(at)
            q = RotationSpline(t, Rotation.from_quat(pose[:, 3:]))(at).as_quat()
            # the model's sign at the step before each tick, so the table stays sign-continuous
            before = np.clip(np.searchsorted(t, at, side="right") - 1, 0, len(t) - 1)
            q = quat_hemisphere_of(q, pose[before, 3:])
            p[-1], q[-1] = pose[-1, :3], pose[-1, 3:]  # the end pose itself, not ~1e-9 from it
        table = pd.DataFrame(np.column_stack([tick_t, p, q]), columns=["t", *POSE])
        table.insert(0, "step", np.arange(n_ticks))
        table.insert(0, "demo_id", demo_id)
        out.append(table)
    table = pd.concat(out, ignore_index=True)[list(TrajectoryRow.model_fields)]
    return table.astype({"demo_id": predicted["demo_id"].dtype})


def figure_path(text: str) -> Path:
    """argparse `type=` for --plot: a path whose suffix is a figure format."""
    path = Path(text)
    if path.suffix.lower().lstrip(".") not in io.FIGURE_FORMATS:
        raise argparse.ArgumentTypeError(
            f"expected a figure file ending {', '.join('.' + f for f in io.FIGURE_FORMATS)}, "
            f"got {text!r}"
        )
    return path


def up_axis_of_project() -> str:
    """`scene.up_axis` of ./params.yaml; its default, with a warning, where there is none."""
    try:
        return io.load_params("scene", SceneParams).up_axis
    except FileNotFoundError:
        default = SceneParams().up_axis
        print(
            f"{PROG}: warning: no ./params.yaml: the top view looks down {default!r} "
            "(scene.up_axis's default)",
            file=sys.stderr,
        )
        return default


def plot_request(
    path: Path, predicted: pd.DataFrame, request: DemoSet, training: DemoSet | None
) -> str:
    """Draw the first MAX_PLOTTED scenes of `request` (world) with their `predicted` paths over
    `training`'s train split (normalised or world, with trajectories) into `path`; what was
    drawn, in words."""
    shown = request.select(request.demo_ids[:MAX_PLOTTED])
    context = None if training is None else training.split("train").to_world()
    io.write_figure(request_figure(predicted, shown, context, up_axis_of_project()), path, PLOT_DPI)
    return f"{len(shown)} of {len(request)} scene(s) drawn -> {path}"


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,  # keep the layout of __doc__
    )
    parser.add_argument("model_dir", type=Path, help="a trained model, e.g. models/tp_transformer")
    parser.add_argument("scenes", type=Path, help="the scenes' objects (.csv or .parquet)")
    parser.add_argument("out", type=Path, help="the predicted trajectories (.csv or .parquet)")
    parser.add_argument(
        "--steps",
        type=steps_spec,
        action="append",
        default=[],
        metavar="N|TASK=N",
        help="trajectory length in steps, of every task (N) or of one (TASK=N, repeatable)",
    )
    parser.add_argument(
        "--rate",
        type=positive_float,
        metavar="HZ",
        help="resample each trajectory at HZ (a controller's rate), by splines through the steps",
    )
    parser.add_argument(
        "--plot",
        type=figure_path,
        metavar="FIGURE",
        help=f"also draw the first {MAX_PLOTTED} scenes' predictions over the training demos",
    )
    args = parser.parse_args(argv)
    if args.out.resolve() == args.scenes.resolve():
        raise ValueError(
            f"{args.out}: the output is the scenes table itself (expected another file: "
            "writing it would replace the request)"
        )

    model = load_model(args.model_dir)
    training: tuple[DemoSet, Path] | None = None
    missing: FileNotFoundError | None = None
    try:
        training = training_data_of_project()
    except FileNotFoundError as err:  # needed only for the lengths --steps does not give
        missing = err
    objects, row_name = read_request(
        args.scenes, position_only_types(training[0]) if training else set()
    )

    def lengths() -> dict[str, int]:
        if training is None:
            assert missing is not None
            raise missing
        return training_lengths(*training)

    tasks = [str(task) for task in objects["task"].unique()]
    steps = requested_lengths(tasks, args.steps, lengths)
    request = request_demos(objects, steps, str(args.scenes), row_name)
    if training is not None:
        for warning in far_from_training(objects, training[0], str(args.scenes), row_name):
            print(f"{PROG}: warning: {warning}", file=sys.stderr)
    predicted = model.predict(request)
    if training is not None:
        for warning in faster_than_training(predicted, request, training[0], str(args.scenes)):
            print(f"{PROG}: warning: {warning}", file=sys.stderr)
    if args.rate is not None:
        predicted = resample_at_rate(predicted, args.rate)
    io.write_user_table(predicted, TrajectoryRow, args.out)
    at = "" if args.rate is None else f" at {args.rate:g} Hz"
    print(f"predict: {len(request)} scene(s) with {args.model_dir}{at} -> {args.out}")
    if args.plot is not None:
        drawn = plot_request(args.plot, predicted, request, training[0] if training else None)
        print(f"predict: {drawn}")


def run(argv: list[str]) -> int:
    """`main` as a command: a refused request is one line on stderr and exit status 1."""
    return run_command(PROG, main, argv)


if __name__ == "__main__":
    sys.exit(run(sys.argv[1:]))
