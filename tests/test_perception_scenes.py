"""`python -m tptraj.perception.scenes`: new scenes from the stereo camera's DLC files to the
request table `tptraj.predict` reads, against the simulator's true object poses."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import yaml

from schemas.params.perception import FitPosesParams, TriangulateParams
from schemas.requests import SceneRequestRow
from tptraj import io
from tptraj.cli import run_command
from tptraj.perception import qc
from tptraj.perception.scenes import (
    PROG,
    SceneFitError,
    main,
    moved_objects,
    scene_requests,
)
from tptraj.perception.session import read_session
from tptraj.predict import read_request

REACH_MM = FitPosesParams().reach_mm


def before_reach(truth: Path, demo_id: str) -> int:
    """The number of camera frames of `demo_id` before the true gripper tip first comes within
    reach of one of its objects: the scene as the camera saw it untouched."""
    trajectories = pd.read_parquet(truth / "trajectories.parquet")
    rows = trajectories[trajectories["demo_id"] == demo_id].sort_values("step")
    tip = rows[["x", "y", "z"]].to_numpy()
    objects = pd.read_parquet(truth / "objects.parquet")
    centres = objects.loc[objects["demo_id"] == demo_id, ["x", "y", "z"]].to_numpy()
    near = np.linalg.norm(tip[:, None] - centres[None], axis=-1).min(axis=1) < REACH_MM
    return int(np.argmax(near)) if near.any() else len(tip)


def first_rows(path: Path, n_rows: int, out: Path) -> None:
    """The DLC CSV `path` with its first `n_rows` frames only (the header rows kept)."""
    lines = path.read_text().splitlines(keepends=True)
    n_header = next(i for i, line in enumerate(lines) if line.split(",")[0].isdigit())
    out.write_text("".join(lines[: n_header + n_rows]))


def run(argv: list[str]) -> int:
    return run_command(PROG, main, argv)


@pytest.fixture
def scenes(small_lab: Any, tmp_path: Path) -> Path:
    """The small lab's demos as new scenes: each demo's DLC files cut before the gripper comes
    near, no tracker export, and the lab's session files."""
    root = tmp_path / "scenes"
    shutil.copytree(small_lab.raw / "session", root / "session")
    shutil.copy(small_lab.raw / "demos.csv", root / "demos.csv")
    for demo in read_session(small_lab.raw).demos:
        n = before_reach(small_lab.truth, demo.demo_id)
        (root / demo.demo_id).mkdir()
        for view in ("left.csv", "right.csv"):
            first_rows(small_lab.raw / demo.demo_id / view, n, root / demo.demo_id / view)
    return root


def test_the_objects_initial_poses_match_the_truth(small_lab: Any, scenes: Path) -> None:
    """Every object of every scene, at the accuracy fit_poses reaches on the whole recordings
    (tests/test_perception_lab.py: 1.4 mm median, p95 5.5 mm; yaw 0.21°, p95 3.3°; measured
    here 1.8 mm, p95 5.7 mm; yaw 0.29°, p95 2.9°), and no object warned of as moved."""
    lab = read_session(scenes)
    table, report = scene_requests(scenes, lab, TriangulateParams(), FitPosesParams())
    io.validate_frame(table, SceneRequestRow, "scenes")
    listed = {(d.demo_id, i, t) for d in lab.demos for i, t in d.individuals.items()}
    found = zip(table["demo_id"], table["individual"], table["object_type"], strict=True)
    assert set(found) == listed and len(table) == len(listed)
    tasks = {d.demo_id: d.task for d in lab.demos}
    assert (table["task"] == table["demo_id"].map(tasks)).all()
    errors = qc.object_errors(
        table, pd.read_parquet(small_lab.truth / "objects.parquet"), small_lab.up_axis
    )
    assert errors["pos_mm"].median() < 2.5 and errors["pos_mm"].quantile(0.95) < 9.0
    assert errors["yaw_deg"].median() < 1.0 and errors["yaw_deg"].quantile(0.95) < 6.0
    for scene, fits in report.items():
        for inst, fit in fits["objects"].items():
            assert fit["frames_used"] >= 3 and fit["reach_frame"] is None, (scene, inst)
    assert moved_objects(report, scenes) == []


def test_objects_moved_while_recorded_are_warned_of(small_lab: Any) -> None:
    """The whole recordings as scenes: the gripper carries objects there, whose poses are then
    a blend of where they were; each such object is named."""
    lab = read_session(small_lab.raw)
    table, report = scene_requests(small_lab.raw, lab, TriangulateParams(), FitPosesParams())
    errors = qc.object_errors(
        table, pd.read_parquet(small_lab.truth / "objects.parquet"), small_lab.up_axis
    )
    warned = moved_objects(report, small_lab.raw)
    far = errors[errors["pos_mm"] > 20.0]
    assert len(far) >= 5, "the recordings should move some objects"
    for demo_id, individual in zip(far["demo_id"], far["individual"], strict=True):
        start = f"{small_lab.raw / demo_id}: {individual!r} moved during the recording"
        assert any(w.startswith(start) for w in warned), (demo_id, individual)
    assert len(warned) <= 2 * len(far)


def test_the_command_writes_the_table_predict_reads(
    scenes: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "request.csv"
    assert run([str(scenes), str(out)]) == 0
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    assert lines[-1] == f"scenes: 30 scene(s), session {scenes / 'session'} -> {out}"
    assert len(lines) == 31 and lines[0].startswith("scenes: pick_place_000 (pick_place): ")
    assert captured.err == ""
    objects, _ = read_request(out)
    lab = read_session(scenes)
    expected, _ = scene_requests(scenes, lab, TriangulateParams(), FitPosesParams())
    pd.testing.assert_frame_equal(objects[expected.columns], expected, check_dtype=False)


def test_without_a_session_folder_the_projects_is_used(
    small_lab: Any,
    scenes: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    shutil.rmtree(scenes / "session")
    project = tmp_path / "project"
    project.mkdir()
    monkeypatch.chdir(project)
    assert run([str(scenes / "typo"), "out.csv"]) == 1
    assert capsys.readouterr().err == (
        f"{PROG}: error: {scenes / 'typo'}: scenes folder not found (expected demos.csv and one "
        "folder of DLC files per scene)\n"
    )
    assert run([str(scenes), "out.csv"]) == 1
    assert capsys.readouterr().err == (
        f"{PROG}: error: {scenes / 'session'}: no session folder (expected the calibration, "
        "camera_to_world and templates: give --session, or run from the project root)\n"
    )
    (project / "params.yaml").write_text(
        yaml.safe_dump({"paths": {"raw": str(small_lab.raw)}, "triangulate": {}, "fit_poses": {}})
    )
    assert run([str(scenes), "out.csv"]) == 0
    assert capsys.readouterr().out.endswith(f"session {small_lab.raw / 'session'} -> out.csv\n")


def test_an_object_no_frame_fits_is_named_and_nothing_is_written(
    scenes: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Every such object is listed, with its frames' rejections; no table is written."""
    lab = read_session(scenes)
    hidden = [(lab.demos[i].demo_id, next(iter(lab.demos[i].individuals))) for i in (3, 17)]
    for demo_id, individual in hidden:
        path = scenes / demo_id / "left.csv"
        table = pd.read_csv(path, header=[0, 1, 2, 3], index_col=0)
        table.loc[:, (slice(None), individual, slice(None), slice(None))] = np.nan
        table.to_csv(path)
    with pytest.raises(SceneFitError) as refused:
        scene_requests(scenes, lab, TriangulateParams(), FitPosesParams())
    message = str(refused.value)
    assert message.startswith("2 object(s) without a pose:\n")
    for demo_id, individual in hidden:
        assert f"{scenes / demo_id}: {individual!r} (" in message
    assert "fits its template (rejected: {'too_few_markers': " in message
    out = tmp_path / "request.csv"
    assert run([str(scenes), str(out)]) == 1
    assert capsys.readouterr().err.startswith(f"{PROG}: error: 2 object(s) without a pose:\n")
    assert not out.exists()


def test_first_frames_are_the_videos_cut_there(small_lab: Any, tmp_path: Path) -> None:
    """scene_requests(first_frames=N) on the whole recordings gives to the last bit what the DLC
    files cut after N frames give, triangulation report included (but the DLC entries read as
    missing, counted over the whole files): the later frames are not read, so the continuity
    check does not judge frame N - 1 against frame N."""
    lab = read_session(small_lab.raw)
    n = min(before_reach(small_lab.truth, d.demo_id) for d in lab.demos)
    cut = tmp_path / "cut"
    shutil.copytree(small_lab.raw / "session", cut / "session")
    shutil.copy(small_lab.raw / "demos.csv", cut / "demos.csv")
    for demo in lab.demos:
        (cut / demo.demo_id).mkdir()
        for view in ("left.csv", "right.csv"):
            first_rows(small_lab.raw / demo.demo_id / view, n, cut / demo.demo_id / view)
    params = TriangulateParams(), FitPosesParams()
    table, report = scene_requests(small_lab.raw, lab, *params, first_frames=n)
    expected, expected_report = scene_requests(cut, read_session(cut), *params)
    pd.testing.assert_frame_equal(table, expected)
    for scene in (d.demo_id for d in lab.demos):
        got, want = report[scene]["triangulated"], expected_report[scene]["triangulated"]
        assert got["frames"] == n
        del got["normalised_missing"], want["normalised_missing"]
        assert got == want
        assert report[scene]["objects"] == expected_report[scene]["objects"]


def test_the_first_frames_of_the_whole_recordings_are_their_scenes(
    small_lab: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--first-frames: the start of each demonstration's video (before the gripper comes near
    in every demo of the small lab: 12 frames) gives the untouched scene's poses, where the
    whole videos give blends of where carried objects were."""
    n = min(before_reach(small_lab.truth, d.demo_id) for d in read_session(small_lab.raw).demos)
    assert n >= 3, "the small lab should leave its scenes untouched for a few frames"
    out = tmp_path / "request.csv"
    assert run([str(small_lab.raw), str(out), "--first-frames", str(n)]) == 0
    assert "warning" not in capsys.readouterr().err
    objects, _ = read_request(out)
    errors = qc.object_errors(
        objects, pd.read_parquet(small_lab.truth / "objects.parquet"), small_lab.up_axis
    )
    assert errors["pos_mm"].median() < 2.5 and errors["pos_mm"].quantile(0.95) < 9.0
    assert errors["yaw_deg"].median() < 1.0 and errors["yaw_deg"].quantile(0.95) < 6.0
    assert run([str(small_lab.raw), str(out)]) == 0
    assert "moved during the recording" in capsys.readouterr().err
