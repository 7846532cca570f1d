"""`python -m tptraj.predict`: a trained model's trajectories for new scenes from a table."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib import pyplot as plt

from schemas.contract import ContractError
from schemas.demos import TrajectoryRow
from schemas.requests import SceneRequestRow
from stages.train import main as train
from tests.test_plots import assert_legible
from tests.test_train_stage import make_project
from tptraj import io
from tptraj.data import POSE, DemoSet, read_stats
from tptraj.geometry import axis_vector, quat_about_axis, quat_angle
from tptraj.models.protocol import load_model
from tptraj.plots import TOP_VIEW, request_figure
from tptraj.predict import (
    MAX_PLOTTED,
    QUAT,
    SPEED_FACTOR,
    faster_than_training,
    largest_steps,
    resample_at_rate,
    run,
)
from tptraj.predict import main as predict

COLUMNS = ["demo_id", "task", "individual", "object_type", "x", "y", "z"]
COLUMNS += ["qx", "qy", "qz", "qw", "has_orientation"]


def request_table(demos: DemoSet) -> pd.DataFrame:
    """The scenes of `demos` as a user's request: one row per object, with its scene's task."""
    task = demos.index.set_index("demo_id")["task"]
    return demos.scenes.assign(task=demos.scenes["demo_id"].map(task))[COLUMNS]


@pytest.fixture
def project(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> DemoSet:
    """A project with `ridge` and `tpgmm` trained on synthetic demos; returns its val demos
    (world mm), whose scenes the tests request."""
    val = make_project(tmp_path, {"ridge": {}, "tpgmm": {"up_axis": "y"}})
    monkeypatch.chdir(tmp_path)
    train(["ridge"])
    train(["tpgmm"])
    return val


@pytest.mark.parametrize("model", ["ridge", "tpgmm"])
def test_predicts_what_the_model_predicts_for_the_tables_scenes(
    project: DemoSet, model: str
) -> None:
    """CSV in, CSV and Parquet out: the model's own prediction of those scenes, at each task's
    training length, to the last bit through the CSV."""
    request_table(project).to_csv("request.csv", index=False)
    predict([f"models/{model}", "request.csv", "out.csv"])
    predict([f"models/{model}", "request.csv", "out.parquet"])
    expected = load_model(f"models/{model}").predict(project.without_trajectories())
    from_csv = io.read_user_table("out.csv", TrajectoryRow)
    from_parquet = io.read_table("out.parquet", TrajectoryRow)
    for got in (from_csv, from_parquet):
        assert list(got["demo_id"].unique()) == list(project.index["demo_id"])
        np.testing.assert_array_equal(got[["step", "t", *POSE]], expected[["step", "t", *POSE]])
    lengths = from_csv.groupby("demo_id").size()
    assert (lengths == project.index.set_index("demo_id")["n_steps"]).all()


def test_quaternions_typed_with_four_decimals_are_normalised(project: DemoSet) -> None:
    """The README's example: rounded quaternions (norm off by ~1e-4) are accepted and
    normalised; the prediction is the model's for the normalised scene."""
    table = request_table(project)
    table[["qx", "qy", "qz", "qw"]] = table[["qx", "qy", "qz", "qw"]].round(4)
    table.to_csv("rounded.csv", index=False)
    predict(["models/ridge", "rounded.csv", "out.csv"])
    q = table[["qx", "qy", "qz", "qw"]].to_numpy()
    scenes = project.scenes.copy()
    scenes[["qx", "qy", "qz", "qw"]] = q / np.linalg.norm(q, axis=1, keepdims=True)
    rounded = DemoSet(project.index, scenes, None)
    expected = load_model("models/ridge").predict(rounded)
    got = io.read_user_table("out.csv", TrajectoryRow)
    np.testing.assert_array_equal(got[POSE], expected[POSE])


def test_an_object_without_orientation_gets_the_identity(project: DemoSet) -> None:
    table = request_table(project).assign(has_orientation=False, qx=0.0, qy=0.0, qz=0.0, qw=0.0)
    table.to_csv("no_q.csv", index=False)
    predict(["models/ridge", "no_q.csv", "out.csv"])
    scenes = project.scenes.assign(has_orientation=False, qx=0.0, qy=0.0, qz=0.0, qw=1.0)
    expected = load_model("models/ridge").predict(DemoSet(project.index, scenes, None))
    got = io.read_user_table("out.csv", TrajectoryRow)
    np.testing.assert_array_equal(got[POSE], expected[POSE])


def test_the_orientation_columns_may_be_left_out(project: DemoSet) -> None:
    """Without `has_orientation` an object has its quaternion; without the quaternion columns
    too, every object is position-only: the same predictions as the explicit tables."""
    table = request_table(project)
    got = {}
    for source, df in {
        "explicit.csv": table.assign(has_orientation=True),
        "no_flag.parquet": table.drop(columns=["has_orientation"]),
        "position_only.csv": table.assign(has_orientation=False, qx=0.0, qy=0.0, qz=0.0, qw=1.0),
        "no_quaternions.csv": table.drop(columns=["qx", "qy", "qz", "qw", "has_orientation"]),
    }.items():
        if source.endswith(".csv"):
            df.to_csv(source, index=False)
        else:
            df.to_parquet(source)
        predict(["models/ridge", source, "out.csv"])
        got[source.split(".")[0]] = io.read_user_table("out.csv", TrajectoryRow)
        Path("out.csv").unlink()
    pd.testing.assert_frame_equal(got["no_flag"], got["explicit"])
    pd.testing.assert_frame_equal(got["no_quaternions"], got["position_only"])
    assert not got["explicit"][POSE].equals(got["position_only"][POSE])
    table.drop(columns=["qw"]).to_csv("three.csv", index=False)
    with pytest.raises(
        ValueError, match=r"three\.csv: columns \['qx', 'qy', 'qz'\] without \['qw'\]"
    ):
        predict(["models/ridge", "three.csv", "out.csv"])
    flags = np.arange(len(table)) == 3
    table.drop(columns=["qx", "qy", "qz", "qw"]).assign(has_orientation=flags).to_csv(
        "flag.csv", index=False
    )
    with pytest.raises(
        ValueError, match=r"flag\.csv: column 'has_orientation' line 5: expected false"
    ):
        predict(["models/ridge", "flag.csv", "out.csv"])
    assert not Path("out.csv").exists()


def test_blank_quaternion_cells_make_an_object_position_only(project: DemoSet) -> None:
    """A CSV typed by hand leaves an object's quaternion blank when its orientation is unknown:
    the same prediction as the identity with `has_orientation` false (before: refused as
    `expected a finite number, got np.float64(nan)`)."""
    table = request_table(project)
    first = np.arange(len(table)) < 3
    quaternion = ["qx", "qy", "qz", "qw"]
    identity = table.copy()
    identity.loc[first, quaternion] = [0.0, 0.0, 0.0, 1.0]
    identity.loc[first, "has_orientation"] = False
    identity.to_csv("identity.csv", index=False)
    blank = table.copy()
    blank.loc[first, quaternion] = np.nan
    blank.loc[first, "has_orientation"] = False
    blank.to_csv("blank.csv", index=False)
    blank.drop(columns=["has_orientation"]).to_csv("blank_no_flag.csv", index=False)
    assert ",,,,False" in Path("blank.csv").read_text()
    got = {}
    for name in ("identity", "blank", "blank_no_flag"):
        predict(["models/ridge", f"{name}.csv", f"{name}_out.csv"])
        got[name] = io.read_user_table(f"{name}_out.csv", TrajectoryRow)
    pd.testing.assert_frame_equal(got["blank"], got["identity"])
    pd.testing.assert_frame_equal(got["blank_no_flag"], got["identity"])
    marked = blank.assign(has_orientation=True)
    marked.to_csv("marked.csv", index=False)
    with pytest.raises(
        ValueError,
        match=r"marked\.csv: column 'has_orientation' line 2: expected false \(its quaternion "
        r"columns \['qx', 'qy', 'qz', 'qw'\] are blank\), got true",
    ):
        predict(["models/ridge", "marked.csv", "out.csv"])
    partly = table.copy()
    partly.loc[3, "qw"] = np.nan
    partly.to_csv("partly.csv", index=False)
    with pytest.raises(ValueError, match=r"partly\.csv: line 5: columns \['qw'\] blank"):
        predict(["models/ridge", "partly.csv", "out.csv"])
    no_x = table.copy()
    no_x.loc[2, "x"] = np.nan
    no_x.to_csv("no_x.csv", index=False)
    with pytest.raises(
        ContractError,
        match=r"no_x\.csv: column 'x' line 4: expected a finite number, got nan \(1 bad row\)",
    ):
        predict(["models/ridge", "no_x.csv", "out.csv"])
    assert not Path("out.csv").exists()


def test_upper_case_suffixes_are_tables_too(project: DemoSet) -> None:
    """`.CSV` / `.PARQUET` (as Windows tools write them) read and write as their formats."""
    request_table(project).to_csv("REQUEST.CSV", index=False)
    predict(["models/ridge", "REQUEST.CSV", "OUT.CSV"])
    predict(["models/ridge", "REQUEST.CSV", "out.PARQUET"])
    from_csv = io.read_user_table("OUT.CSV", TrajectoryRow)
    assert Path("OUT.CSV").read_text().startswith("demo_id,step,t,")
    pd.testing.assert_frame_equal(from_csv, io.read_table("out.PARQUET", TrajectoryRow))
    assert io.user_table_rows("OUT.CSV", len(from_csv))(0) == "line 2"


def test_a_csvs_rows_are_named_by_their_line_and_a_parquets_by_position(tmp_path: Path) -> None:
    csv = tmp_path / "t.csv"
    csv.write_text("a,b\n1,2\n\n   \n3,4\n")  # pandas skips the blank lines
    assert [io.user_table_rows(csv, 2)(r) for r in (0, 1)] == ["line 2", "line 5"]
    # a quoted cell spanning lines: the count disagrees, so positions, not guessed lines
    assert io.user_table_rows(csv, 3)(2) == "row 2"
    assert io.user_table_rows(tmp_path / "t.parquet", 2)(1) == "row 1"


def test_a_type_recorded_position_only_stays_so(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Where the training data has a type only without orientation, a request that leaves
    `has_orientation` out gets false for it (the same prediction as the explicit table), and
    one that marks it true is refused, naming the row and the type."""
    val = make_project(tmp_path, {"tpgmm": {"up_axis": "y"}})
    monkeypatch.chdir(tmp_path)
    for folder in ("data/normalised", "data/augmented"):
        demos = DemoSet.read(folder)
        plate = demos.scenes["object_type"] == "plate"
        scenes = demos.scenes.copy()
        scenes.loc[plate, ["qx", "qy", "qz", "qw", "has_orientation"]] = (0.0, 0.0, 0.0, 1.0, False)
        DemoSet(demos.index, scenes, demos.trajectories).write(folder)
    train(["tpgmm"])
    table = request_table(val)
    is_plate = (table["object_type"] == "plate").to_numpy()
    assert is_plate.any() and not is_plate.all()
    table.assign(has_orientation=~is_plate).to_csv("explicit.csv", index=False)
    table.drop(columns=["has_orientation"]).to_csv("no_flag.csv", index=False)
    predict(["models/tpgmm", "explicit.csv", "explicit_out.csv"])
    predict(["models/tpgmm", "no_flag.csv", "no_flag_out.csv"])
    explicit = io.read_user_table("explicit_out.csv", TrajectoryRow)
    pd.testing.assert_frame_equal(io.read_user_table("no_flag_out.csv", TrajectoryRow), explicit)
    # the plate's frame would turn with its quaternion: another prediction
    table.assign(has_orientation=True).to_csv("all_true.csv", index=False)
    scenes = val.scenes.assign(has_orientation=True)
    oriented = load_model("models/tpgmm").predict(DemoSet(val.index, scenes, None))
    assert np.abs(oriented[POSE].to_numpy() - explicit[POSE].to_numpy()).max() > 1.0
    first = int(np.argmax(is_plate))
    with pytest.raises(
        ValueError,
        match=rf"all_true\.csv: column 'has_orientation' line {first + 2}: expected false for "
        r"object type 'plate', which every training demo has position-only",
    ):
        predict(["models/tpgmm", "all_true.csv", "out.csv"])


def test_steps_flag_and_parquet_request(project: DemoSet) -> None:
    task = project.index["task"].iloc[0]
    one_task = project.select(project.index.loc[project.index["task"] == task, "demo_id"])
    request_table(one_task).to_parquet("request.parquet")
    n_steps = int(one_task.index["n_steps"].iloc[0])
    predict(["models/ridge", "request.parquet", "out.csv", "--steps", str(n_steps)])
    got = io.read_user_table("out.csv", TrajectoryRow)
    assert len(got) == n_steps * len(one_task) and len(one_task) >= 2
    with pytest.raises(SystemExit):
        predict(["models/ridge", "request.parquet", "out.csv", "--steps", "0"])


def test_steps_per_task(project: DemoSet) -> None:
    """`--steps TASK=N` sets one task's length, the others keep their training length; with
    every task given, the training data is not needed (params.yaml removed)."""
    first = project.index.groupby("task")["n_steps"].first()
    lengths = {str(task): int(n) for task, n in first.items()}
    tasks = sorted(lengths)
    assert len(tasks) >= 2, "the fixture should request two tasks"
    request_table(project).to_csv("request.csv", index=False)
    predict(["models/ridge", "request.csv", "default.csv"])
    default = io.read_user_table("default.csv", TrajectoryRow)
    predict(
        ["models/ridge", "request.csv", "one.csv", "--steps", f"{tasks[0]}={lengths[tasks[0]]}"]
    )
    pd.testing.assert_frame_equal(io.read_user_table("one.csv", TrajectoryRow), default)
    # the frame models refuse another length than their DTW one, naming it
    with pytest.raises(ValueError, match=rf"asks for n_steps = 7, task '{tasks[1]}' was fitted"):
        predict(["models/ridge", "request.csv", "out.csv", "--steps", f"{tasks[1]}=7"])
    cases = {
        (f"{tasks[0]}=3", f"{tasks[0]}=4"): rf"task '{tasks[0]}' given two lengths, 3 and 4",
        ("3", "4"): r"one N for every task, got 3 and 4",
        ("jugle=5",): r"task 'jugle' is not requested by any scene \(tasks: "
        + re.escape(str(tasks)),
    }
    for specs, message in cases.items():
        argv = [arg for spec in specs for arg in ("--steps", spec)]
        with pytest.raises(ValueError, match=message):
            predict(["models/ridge", "request.csv", "out.csv", *argv])
    for bad in ("=5", "pick=0", "pick=x"):
        with pytest.raises(SystemExit):
            predict(["models/ridge", "request.csv", "out.csv", "--steps", bad])
    assert not Path("out.csv").exists()
    Path("params.yaml").unlink()
    given = [arg for t in tasks for arg in ("--steps", f"{t}={lengths[t]}")]
    predict(["models/ridge", "request.csv", "all.csv", *given])
    pd.testing.assert_frame_equal(io.read_user_table("all.csv", TrajectoryRow), default)


def circling(rate_hz: float, n_steps: int, demo_id: str = "circle") -> pd.DataFrame:
    """A model's trajectory table of a known continuous motion sampled at `rate_hz`: positions
    on a helix (mm) and a constant-rate turn about z, its quaternions with qw < 0 (a table's
    sign is its model's choice)."""
    t = np.arange(n_steps) / rate_hz
    q = -quat_about_axis(np.array([0.0, 0.0, 1.0]), HELIX_TURN_RAD_S * t)
    table = pd.DataFrame(np.column_stack([t, helix(t), q]), columns=["t", *POSE])
    table.insert(0, "step", np.arange(n_steps))
    table.insert(0, "demo_id", demo_id)
    return table


HELIX_TURN_RAD_S = 0.7


def helix(t: np.ndarray) -> np.ndarray:
    """(N, 3) mm at the times t (N,) s: 100 mm radius at 1 rad/s, rising 10 mm/s."""
    return np.column_stack([100 * np.cos(t), 100 * np.sin(t), 10 * t])


def test_rate_resamples_through_the_models_steps_to_the_true_motion() -> None:
    """--rate on a known motion sampled at the lab's 12.5 Hz (its measured rate's float noise
    included): the 100 Hz ticks are uniform, start at the first step and end on the last pose at
    the first tick at or after it; they pass through every step, lie within 0.5 µm and 1e-4° of
    the true motion (straight lines would be 80 µm off), and keep the velocity continuous."""
    model_rate = 1 / 0.0800000000001
    steps = circling(model_rate, 159)
    got = resample_at_rate(steps, 100.0)
    assert list(got.columns) == list(TrajectoryRow.model_fields)
    t = got["t"].to_numpy()
    assert len(got) == 1265 and t[-1] == pytest.approx(12.64) and t[0] == 0.0
    np.testing.assert_array_equal(got["step"], np.arange(1265))
    np.testing.assert_allclose(np.diff(t), 0.01, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got[POSE].iloc[-1], steps[POSE].iloc[-1], rtol=0, atol=1e-9)
    on_steps = got.iloc[::8]  # every 8th 100 Hz tick is a 12.5 Hz step
    assert len(on_steps) == len(steps)
    np.testing.assert_allclose(on_steps[POSE], steps[POSE], rtol=0, atol=1e-6)
    truth = helix(t)
    assert np.abs(got[["x", "y", "z"]].to_numpy() - truth).max() < 5e-4
    turn = quat_about_axis(np.array([0.0, 0.0, 1.0]), HELIX_TURN_RAD_S * t)
    assert np.degrees(quat_angle(got[QUAT].to_numpy(), turn)).max() < 1e-4
    q = got[QUAT].to_numpy()
    assert (np.sum(q[1:] * q[:-1], axis=1) > 0).all() and q[0, 3] < 0, "the model's signs"

    # the velocity's change per tick: the helix's 100 mm/s² turn it by 1 mm/s, and no step of
    # the model makes it jump, as straight lines between the steps do (by 8 mm/s)
    def velocity_change(position: np.ndarray) -> float:
        return float(np.linalg.norm(np.diff(position, n=2, axis=0), axis=1).max() / 0.01)

    linear = np.column_stack([np.interp(t, steps["t"], steps[c]) for c in ("x", "y", "z")])
    assert np.abs(linear - truth).max() > 0.05
    assert velocity_change(got[["x", "y", "z"]].to_numpy()) < 1.1
    assert velocity_change(linear) > 7


def test_rate_keeps_each_scene_and_refuses_what_cannot_be_resampled() -> None:
    two = pd.concat([circling(12.5, 5, "a"), circling(12.5, 1, "b")], ignore_index=True)
    got = resample_at_rate(two, 25.0)
    assert got.groupby("demo_id", sort=False).size().to_dict() == {"a": 9, "b": 1}
    np.testing.assert_allclose(got[POSE].iloc[-1], two[POSE].iloc[-1])
    stalled = circling(12.5, 4, "stalled")
    stalled["t"] = stalled["t"].where(stalled["step"] != 2, stalled["t"][1])
    with pytest.raises(ValueError, match=r"scene 'stalled': expected times that increase"):
        resample_at_rate(stalled, 100.0)


def test_rate_flag_writes_the_resampled_prediction(project: DemoSet) -> None:
    request_table(project).to_csv("request.csv", index=False)
    predict(["models/ridge", "request.csv", "steps.csv"])
    predict(["models/ridge", "request.csv", "ticks.csv", "--rate", "50"])
    steps = io.read_user_table("steps.csv", TrajectoryRow)
    ticks = io.read_user_table("ticks.csv", TrajectoryRow)
    pd.testing.assert_frame_equal(ticks, resample_at_rate(steps, 50.0), check_exact=False)
    assert ticks["demo_id"].unique().tolist() == steps["demo_id"].unique().tolist()
    for bad in ("0", "-5", "nan", "inf", "fast"):
        with pytest.raises(SystemExit):
            predict(["models/ridge", "request.csv", "bad.csv", "--rate", bad])
    assert not Path("bad.csv").exists()


def test_largest_steps_are_each_demos_largest_motion_between_two_steps() -> None:
    """Steps of 1, 2, 5 and 3 mm turning 0°, 10°, 3° and 4° about z (the table's quaternion
    signs flipping, which is no turn): 5 mm from step 2, 10° from step 1, whatever the times;
    a demo of one step has zeros."""
    moves = np.cumsum([0.0, 1, 2, 5, 3])
    turns = np.radians(np.cumsum([0.0, 0, 10, 3, 4]))
    q = quat_about_axis(np.array([0.0, 0.0, 1.0]), turns) * np.array([[1], [-1], [1], [-1], [1]])
    table = pd.DataFrame(np.column_stack([moves, 0 * moves, 0 * moves, q]), columns=POSE)
    table.insert(0, "t", [0.0, 0.1, 2.1, 2.2, 3.0])  # a phase-aligned demo's own times
    table.insert(0, "step", np.arange(5))
    table.insert(0, "demo_id", "line")
    both = pd.concat([table.iloc[::-1], circling(12.5, 1, "one")], ignore_index=True)
    steps = largest_steps(both).set_index("demo_id")
    assert list(steps.index) == ["line", "one"]
    line = steps.loc["line"].to_dict()
    assert line["mm"] == pytest.approx(5.0) and line["step_mm"] == 2
    assert line["deg"] == pytest.approx(10.0) and line["step_deg"] == 1
    assert steps.loc["one"].to_numpy().tolist() == [0.0, 0, 0.0, 0]


def test_a_prediction_faster_than_every_demo_is_warned_of(
    project: DemoSet, capsys: pytest.CaptureFixture[str]
) -> None:
    """The model's own prediction is not warned of; its paths stretched about their start to
    just under SPEED_FACTOR times the largest training step are not either, just over it they
    are, naming the first such scene; every 4th step alone (what too few --steps do: 3 or 4
    of 12 or 16) is warned of once per task and kind of motion."""
    request_table(project).to_csv("request.csv", index=False)
    assert run(["models/ridge", "request.csv", "out.csv"]) == 0
    assert "warning" not in capsys.readouterr().err
    predicted = io.read_user_table("out.csv", TrajectoryRow)
    training = DemoSet.read("data/normalised", read_stats("data/normalised/stats.json"))
    assert faster_than_training(predicted, project, training, "request.csv") == []
    train = training.split("train").to_world()
    assert train.trajectories is not None
    largest = largest_steps(train.trajectories).merge(train.index[["demo_id", "task"]])
    largest_mm = largest.groupby("task")["mm"].max()
    asked = largest_steps(predicted).merge(project.index[["demo_id", "task"]])
    ratio = asked["mm"].to_numpy() / largest_mm[asked["task"]].to_numpy()
    worst = int(np.argmax(ratio))
    xyz = ["x", "y", "z"]

    def stretched(factor: float) -> pd.DataFrame:
        start = predicted.groupby("demo_id")[xyz].transform("first")
        return predicted.assign(**{c: start[c] + factor * (predicted[c] - start[c]) for c in xyz})

    factor = SPEED_FACTOR / float(ratio[worst])
    assert faster_than_training(stretched(factor * 0.999), project, training, "f.csv") == []
    over = faster_than_training(stretched(factor * 1.001), project, training, "f.csv")
    task, scene = asked["task"][worst], asked["demo_id"][worst]
    n = int((project.index["task"] == task).sum())
    assert len(over) == 1 and over[0].startswith(
        f"f.csv: the predicted gripper of 1 of the {n} scenes of task '{task}' translates "
        "farther in one step than 1.5 times the largest step of a training demo, e.g. scene "
        f"'{scene}': {SPEED_FACTOR * 1.001 * largest_mm[task]:.1f} mm from step "
        f"{asked['step_mm'][worst]}"
    )
    assert over[0].endswith("look at it (--plot) before a robot runs it")
    sparse = predicted[predicted["step"] % 4 == 0].assign(step=lambda p: p["step"] // 4)
    rushed = faster_than_training(sparse, project, training, "request.csv")
    tasks = sorted(project.index["task"].unique())
    assert len(rushed) == 2 * len(tasks)
    assert " translates farther " in rushed[0] and " turns farther " in rushed[1]
    assert " ° from step " in rushed[1] and " s; the largest training step: " in rushed[1]
    # a task whose train demos have no orientation has no rotation to compare with
    unoriented = training.index.assign(has_orientation=training.index["task"] != tasks[0])
    training = DemoSet(unoriented, training.scenes, training.trajectories, training.stats)
    rushed = faster_than_training(sparse, project, training, "request.csv")
    assert len(rushed) == 2 * len(tasks) - 1 and " translates " in rushed[0]
    assert not any(f"task '{tasks[0]}' turns" in w for w in rushed)


def test_bad_requests_name_the_file_row_and_column_and_write_nothing(project: DemoSet) -> None:
    table = request_table(project)
    cases = {
        "no_task.csv": (table.drop(columns=["task"]), ContractError, r"no_task\.csv.*'task'"),
        "bad_q.csv": (
            table.assign(qx=0.0, qy=0.0, qz=0.0, qw=np.where(np.arange(len(table)) == 2, 0.99, 1)),
            ValueError,
            r"bad_q\.csv: columns \['qx', 'qy', 'qz', 'qw'\] line 4: expected a unit quaternion",
        ),
        "two_tasks.csv": (
            table.assign(task=np.where(np.arange(len(table)) == 0, "other", table["task"])),
            ValueError,
            rf"two_tasks\.csv: scene '{table['demo_id'].iloc[0]}' \(line 2, line 3\) .*'task'",
        ),
        "new_task.csv": (
            table.assign(task="juggle"),
            ValueError,
            r"new_task\.csv: task 'juggle' has no trajectory length",
        ),
    }
    for name, (df, error, message) in cases.items():
        df.to_csv(name, index=False)
        with pytest.raises(error, match=message):
            predict(["models/ridge", name, f"out_{name}"])
        assert not Path(f"out_{name}").exists(), name
    # a spreadsheet set to German saves "CSV" so; before, 'unknown column demo_id;task;…'
    table.to_csv("semicolons.csv", index=False, sep=";", decimal=",")
    with pytest.raises(ValueError, match=r"semicolons\.csv: line 1: .* by ';', expected ','"):
        predict(["models/ridge", "semicolons.csv", "out.csv"])
    assert not Path("out.csv").exists()
    table.to_csv("request.txt", index=False)
    with pytest.raises(ValueError, match=r"request\.txt: expected a \.csv or \.parquet table"):
        predict(["models/ridge", "request.txt", "out.csv"])
    table.to_csv("request.csv", index=False)
    with pytest.raises(ValueError, match=r"out\.json: expected a \.csv or \.parquet output"):
        predict(["models/ridge", "request.csv", "out.json"])
    with pytest.raises(ValueError, match=r"request\.csv: the output is the scenes table itself"):
        predict(["models/ridge", "request.csv", "./request.csv"])
    assert io.read_user_table("request.csv", SceneRequestRow).shape[0] == len(table)
    with pytest.raises(
        FileNotFoundError, match=r"absent\.csv: not found \(expected a SceneRequestRow"
    ):
        predict(["models/ridge", "absent.csv", "out.csv"])
    # a mistyped key, or the models folder itself: the trained models are listed
    trained = r"not a trained model \(no config\.json; the trained models {}: "
    trained += r"models/ridge, models/tpgmm\)"
    with pytest.raises(FileNotFoundError, match=r"models/tp_gmm: " + trained.format("beside it")):
        predict(["models/tp_gmm", "request.csv", "out.csv"])
    with pytest.raises(FileNotFoundError, match=r"models: " + trained.format("inside it")):
        predict(["models", "request.csv", "out.csv"])
    Path("params.yaml").unlink()
    with pytest.raises(FileNotFoundError, match=r"params\.yaml.*pass --steps N"):
        predict(["models/ridge", "request.csv", "out.csv"])


def test_a_users_csv_keeps_names_as_text_and_reads_whole_numbers_as_floats(
    tmp_path: Path,
) -> None:
    path = tmp_path / "scene.csv"
    path.write_text(
        "demo_id,task,individual,object_type,x,y,z,qx,qy,qz,qw,has_orientation\n"
        "001,pick,cup1,cup,-1700,0,-1650,0,0,0,1,true\n"
    )
    table = io.read_user_table(path, SceneRequestRow)
    assert table["demo_id"].iloc[0] == "001" and table["x"].dtype == np.float64
    assert bool(table["has_orientation"].iloc[0]) is True


def test_the_command_reports_a_refused_request_in_one_line(
    project: DemoSet, capsys: pytest.CaptureFixture[str]
) -> None:
    """As argparse reports a usage error: exit status 1 and the message, not a traceback."""
    request_table(project).to_csv("request.csv", index=False)
    assert run(["models/ridge", "request.csv", "out.csv"]) == 0
    assert run(["models/tp_gmm", "request.csv", "again.csv"]) == 1
    err = capsys.readouterr().err
    assert err == (
        "python -m tptraj.predict: error: models/tp_gmm: not a trained model (no config.json; "
        "the trained models beside it: models/ridge, models/tpgmm)\n"
    )
    assert not Path("again.csv").exists()


def test_a_request_far_outside_the_training_scenes_is_warned_of(
    project: DemoSet, capsys: pytest.CaptureFixture[str]
) -> None:
    """A table typed in metres is predicted (the models extrapolate without a word), with one
    warning per task on stderr naming the first such object's line."""
    table = request_table(project)
    table.to_csv("request.csv", index=False)
    assert run(["models/ridge", "request.csv", "out.csv"]) == 0
    assert "warning" not in capsys.readouterr().err
    table.assign(**{c: table[c] / 1000 for c in ("x", "y", "z")}).to_csv("metres.csv", index=False)
    assert run(["models/ridge", "metres.csv", "out_m.csv"]) == 0
    # the extrapolated paths may also move faster than any demo: faster_than_training's own
    warnings = [w for w in capsys.readouterr().err.splitlines() if " objects of task " in w]
    tasks = sorted(table["task"].unique())
    assert len(warnings) == len(tasks)
    first = table.index[table["task"] == tasks[0]][0]
    n = int((table["task"] == tasks[0]).sum())
    assert warnings[0].startswith(
        f"python -m tptraj.predict: warning: metres.csv: {n} of the {n} objects of task "
        f"'{tasks[0]}' lie farther than 5 times the farthest training object from their centre, "
        f"e.g. line {first + 2}: '{table['individual'][first]}' at ("
    )
    assert warnings[0].endswith("so the prediction extrapolates (are the positions world mm?)")
    assert Path("out_m.csv").exists()


def test_plot_draws_each_scenes_prediction_over_its_tasks_training_demos(
    project: DemoSet, capsys: pytest.CaptureFixture[str]
) -> None:
    """--plot: per scene, the predicted path seen from above (scene.up_axis y: z right, x up)
    with the scene's objects, and x, y, z over time, each over the grey paths of the task's
    training demos; legible, and written as a PNG beside the table."""
    request_table(project).to_csv("request.csv", index=False)
    assert run(["models/ridge", "request.csv", "out.csv", "--plot", "check.png"]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == (
        f"predict: {len(project)} of {len(project)} scene(s) drawn -> check.png"
    )
    assert Path("check.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    predicted = io.read_user_table("out.csv", TrajectoryRow)
    training = DemoSet.read("data/normalised", read_stats("data/normalised/stats.json"))
    training = training.split("train").to_world()
    fig = request_figure(predicted, project.without_trajectories(), training, "y")
    assert_legible(fig, "request figure")
    axes = np.array(fig.axes).reshape(len(project), 4)
    for row, scene in zip(axes, project.demo_ids, strict=True):
        path = predicted[predicted["demo_id"] == scene]
        task = project.index.set_index("demo_id")["task"][scene]
        top = row[0]
        (line,) = [ln for ln in top.get_lines() if str(ln.get_gid()).startswith("predicted_")]
        np.testing.assert_array_equal(line.get_xdata(), path["z"])
        np.testing.assert_array_equal(line.get_ydata(), path["x"])
        grey = [ln for ln in top.get_lines() if str(ln.get_gid()).startswith("training_")]
        assert len(grey) == len(training.task(task))
        objects = project.scenes[project.scenes["demo_id"] == scene]
        legend = [t.get_text() for t in top.get_legend().get_texts()]
        assert legend == [
            f"{i} ({t})" for i, t in zip(objects["individual"], objects["object_type"], strict=True)
        ]
        for ax, axis in zip(row[1:], ["x", "y", "z"], strict=True):
            (line,) = [ln for ln in ax.get_lines() if str(ln.get_gid()).startswith("predicted_")]
            np.testing.assert_array_equal(line.get_xdata(), path["t"])
            np.testing.assert_array_equal(line.get_ydata(), path[axis])
    plt.close(fig)


@pytest.mark.parametrize("up_axis", ["x", "y", "z", "-x", "-y", "-z"])
def test_the_top_view_is_seen_from_above_not_mirrored(up_axis: str) -> None:
    right, up = TOP_VIEW[up_axis]
    np.testing.assert_array_equal(
        np.cross(axis_vector(right), axis_vector(up)), axis_vector(up_axis)
    )


def test_plot_draws_the_first_scenes_of_a_long_request_and_refuses_other_suffixes(
    project: DemoSet, capsys: pytest.CaptureFixture[str]
) -> None:
    table = request_table(project)
    long = pd.concat([table, table.assign(demo_id=table["demo_id"] + "_again")])
    n_scenes = long["demo_id"].nunique()
    assert n_scenes > MAX_PLOTTED, "the test needs more scenes than a figure draws"
    long.to_csv("long.csv", index=False)
    assert run(["models/ridge", "long.csv", "out.csv", "--plot", "check.svg"]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == (
        f"predict: {MAX_PLOTTED} of {n_scenes} scene(s) drawn -> check.svg"
    )
    drawing = Path("check.svg").read_text()
    assert drawing.count('id="predicted_') == 4 * MAX_PLOTTED
    assert 'id="training_' in drawing
    with pytest.raises(SystemExit) as exit_status:
        run(["models/ridge", "long.csv", "other.csv", "--plot", "check.jpg"])
    assert exit_status.value.code == 2
    assert "argument --plot: expected a figure file ending .png, .svg, .pdf, got 'check.jpg'" in (
        capsys.readouterr().err
    )
    assert not Path("other.csv").exists() and not Path("check.jpg").exists()


def test_plot_without_a_project_draws_the_predictions_alone(
    project: DemoSet,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Outside a project (lengths from --steps) there is no training data to draw, and the top
    view looks down scene.up_axis's default, with a warning."""
    request_table(project).to_csv("request.csv", index=False)
    model = Path("models/ridge").resolve()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    lengths = project.index.groupby("task")["n_steps"].first()
    steps = [f"--steps={task}={n}" for task, n in lengths.items()]
    assert run([str(model), "../request.csv", "out.csv", *steps, "--plot", "c.svg"]) == 0
    assert "warning: no ./params.yaml: the top view looks down 'y'" in capsys.readouterr().err
    drawing = Path("c.svg").read_text()
    assert drawing.count('id="predicted_') == 4 * len(project)
    assert 'id="training_' not in drawing
