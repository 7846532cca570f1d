"""import_poses: the pose-level format -> scenes / trajectories / index (issue 3 item 4)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from schemas.contract import validate_frame
from schemas.demos import IndexRow, SceneRow, TrajectoryRow
from schemas.params.importer import ImportPosesParams
from tptraj import io
from tptraj.importers import (
    DatasetFormatError,
    import_pose_level,
    read_pose_level,
    resolve_dataset,
)


def _dataset(
    rng: np.random.Generator, n_demos: int = 3, steps: int = 5
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    ids = [f"d{i}" for i in range(n_demos)]
    scenes = pd.DataFrame(
        [
            {
                "demo_id": d,
                "individual": ind,
                "object_type": typ,
                "x": rng.normal(),
                "y": rng.normal(),
                "z": rng.normal(),
                "qx": 0.0,
                "qy": 0.0,
                "qz": np.sin(0.2),
                "qw": np.cos(0.2),
            }
            for d in ids
            for ind, typ in (("cup1", "cup"), ("box1", "box"))
        ]
    )
    rows = []
    for d in ids:
        for s in range(steps):
            rows.append(
                {
                    "demo_id": d,
                    "step": s,
                    "x": 10.0 * s,
                    "y": 1.0,
                    "z": -2.0,
                    "qx": 0.0,
                    "qy": 0.0,
                    "qz": 0.0,
                    "qw": 1.0,
                }
            )
    traj = pd.DataFrame(rows)
    demos = pd.DataFrame(
        {"demo_id": ids, "task": ["pick"] * n_demos, "split": ["train", "val", "test"][:n_demos]}
    )
    return scenes, traj, demos


def _check_contract(result):
    validate_frame(result.scenes, SceneRow)
    validate_frame(result.trajectories, TrajectoryRow)
    validate_frame(result.index, IndexRow)


def test_full_pose_import_keeps_values_and_splits(rng):
    scenes, traj, demos = _dataset(rng)
    # shuffled rows and one quaternion given with the other sign: order and sign are fixed
    traj = traj.sample(frac=1.0, random_state=0).reset_index(drop=True)
    flip = (traj["demo_id"] == "d1") & (traj["step"] == 2)
    traj.loc[flip, ["qx", "qy", "qz", "qw"]] = [0.0, 0.0, 0.0, -1.0]
    result = import_pose_level(scenes, traj, demos, ImportPosesParams(name="lab"))
    _check_contract(result)
    assert list(result.index["split"]) == ["train", "val", "test"]
    assert set(result.index["source"]) == {"lab"}
    assert result.index["has_orientation"].all() and result.scenes["has_orientation"].all()
    d1 = result.trajectories[result.trajectories["demo_id"] == "d1"]
    np.testing.assert_array_equal(d1["step"], np.arange(5))
    np.testing.assert_allclose(d1["x"], 10.0 * np.arange(5))
    np.testing.assert_allclose(d1["t"], np.arange(5) / 12.5)
    np.testing.assert_allclose(d1[["qx", "qy", "qz", "qw"]].to_numpy(), [[0, 0, 0, 1]] * 5)
    assert result.report["quaternion_sign_flips_fixed"] == 1
    got = result.scenes.set_index(["demo_id", "individual"])
    exp = scenes.set_index(["demo_id", "individual"])
    np.testing.assert_allclose(got.loc[exp.index, ["x", "y", "z"]], exp[["x", "y", "z"]])


def test_position_only_is_declared_and_written_as_identity(rng):
    scenes, traj, demos = _dataset(rng)
    scenes = scenes.drop(columns=["qx", "qy", "qz", "qw"])
    traj = traj.drop(columns=["qx", "qy", "qz", "qw"])
    params = ImportPosesParams(gripper_orientation=False, object_orientation=False, length_unit="m")
    result = import_pose_level(scenes, traj, demos, params)
    _check_contract(result)
    assert not result.index["has_orientation"].any()
    assert not result.scenes["has_orientation"].any()
    np.testing.assert_array_equal(
        result.trajectories[["qx", "qy", "qz", "qw"]].to_numpy(), np.tile([0, 0, 0, 1.0], (15, 1))
    )
    # metres -> mm
    np.testing.assert_allclose(result.trajectories["x"].iloc[:5], 10_000.0 * np.arange(5))


def test_orientation_declared_but_absent_is_refused(rng):
    scenes, traj, demos = _dataset(rng)
    with pytest.raises(
        DatasetFormatError, match=r"trajectories: missing column 'qx'.*gripper_orientation = true"
    ):
        import_pose_level(scenes, traj.drop(columns=["qx"]), demos, ImportPosesParams())


def test_time_column_orders_steps_without_step_column(rng):
    scenes, traj, demos = _dataset(rng)
    traj["t"] = 100.0 + 0.5 * traj["step"]
    result = import_pose_level(scenes, traj.drop(columns=["step"]), demos, ImportPosesParams())
    d0 = result.trajectories[result.trajectories["demo_id"] == "d0"]
    np.testing.assert_allclose(d0["t"], 0.5 * np.arange(5))
    np.testing.assert_array_equal(d0["step"], np.arange(5))


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda s, t, d: (s.drop(columns=["object_type"]), t, d),
            r"scenes.csv: missing column 'object_type'",
        ),
        (
            lambda s, t, d: (s, t.assign(y=t["y"].where(t.index != 7, np.nan)), d),
            r"trajectories.csv: row 9, column 'y': expected a finite number",
        ),
        (
            lambda s, t, d: (s, t.assign(x=t["x"].astype(object).where(t.index != 3, "abc")), d),
            r"row 5, column 'x': expected a finite number, got 'abc'",
        ),
        (
            lambda s, t, d: (s.assign(qw=s["qw"].where(s.index != 2, 0.5)), t, d),
            r"scenes.csv: row 4, columns .*expected a unit quaternion",
        ),
        (lambda s, t, d: (s, t[t["step"] != 2], d), r"column 'step': expected step 2 .*got 3"),
        (
            lambda s, t, d: (s, pd.concat([t, t.iloc[[0]]], ignore_index=True), d),
            r"trajectories.csv: row 17, column 'step': value 0 repeats within demo 'd0'",
        ),
        (
            lambda s, t, d: (s, t, d.iloc[:2]),
            r"trajectories.csv: demo 'd2' is not listed in demos.csv",
        ),
        (
            lambda s, t, d: (s[s["demo_id"] != "d1"], t, d),
            r"demos.csv: demo 'd1' has no rows in scenes.csv",
        ),
        (
            lambda s, t, d: (s, t, d.assign(split=["train", "valid", "test"])),
            r"demos.csv: row 3, column 'split': expected one of .* got 'valid'",
        ),
        (
            lambda s, t, d: (s.drop(index=5), t, d),
            r"scenes.csv: demo 'd2' \(task 'pick'\) has objects \['cup1'\], expected",
        ),
        (
            lambda s, t, d: (s.assign(demo_id=s["demo_id"].where(s.index != 0, "")), t, d),
            r"scenes.csv: row 2, column 'demo_id': expected a non-empty string",
        ),
    ],
)
def test_bad_files_name_file_row_column(rng, edit, message):
    """Rows as the file counts them: data position i of a CSV is its line i + 2."""
    scenes, traj, demos = edit(*_dataset(rng))
    names = {"scenes": "scenes.csv", "trajectories": "trajectories.csv", "demos": "demos.csv"}
    with pytest.raises(DatasetFormatError, match=message):
        import_pose_level(scenes, traj, demos, ImportPosesParams(), names)


def test_row_numbers_are_the_files_own(tmp_path, rng):
    scenes, traj, demos = _dataset(rng)
    traj.loc[7, "y"] = np.nan
    tables = (("scenes", scenes), ("trajectories", traj), ("demos", demos))
    for name, df in tables:
        df.to_csv(tmp_path / f"{name}.csv", index=False)
    lines = (tmp_path / "trajectories.csv").read_text().splitlines()
    assert lines[9 - 1].split(",")[list(traj.columns).index("y")] == ""  # line 9 holds the NaN
    with pytest.raises(DatasetFormatError, match=r"trajectories\.csv: row 9, column 'y'"):
        read_pose_level(tmp_path, ImportPosesParams())
    for name, df in tables:
        (tmp_path / f"{name}.csv").unlink()
        df.to_parquet(tmp_path / f"{name}.parquet", index=False)
    # Parquet rows count from 1: data position 7 is row 8
    with pytest.raises(DatasetFormatError, match=r"trajectories\.parquet: row 8, column 'y'"):
        read_pose_level(tmp_path, ImportPosesParams())


def test_no_demos_file_needs_a_task(rng):
    scenes, traj, _ = _dataset(rng)
    with pytest.raises(DatasetFormatError, match=r"import_poses\.task"):
        import_pose_level(scenes, traj, None, ImportPosesParams())
    result = import_pose_level(scenes, traj, None, ImportPosesParams(task="pour"))
    assert set(result.index["task"]) == {"pour"} and set(result.index["split"]) == {"unassigned"}


def test_reader_accepts_csv_and_parquet_alike(tmp_path, rng):
    scenes, traj, demos = _dataset(rng)
    csv_dir, pq_dir = tmp_path / "csv", tmp_path / "pq"
    csv_dir.mkdir()
    pq_dir.mkdir()
    for name, df in (("scenes", scenes), ("trajectories", traj), ("demos", demos)):
        df.to_csv(csv_dir / f"{name}.csv", index=False)
        df.to_parquet(pq_dir / f"{name}.parquet", index=False)
    a = read_pose_level(csv_dir, ImportPosesParams())
    b = read_pose_level(pq_dir, ImportPosesParams())
    pd.testing.assert_frame_equal(a.trajectories, b.trajectories)
    pd.testing.assert_frame_equal(a.scenes, b.scenes)
    scenes.to_csv(csv_dir / "scenes.csv", index=False, sep=";", decimal=",")
    with pytest.raises(ValueError, match=r"scenes\.csv: line 1: .* by ';', expected ','"):
        read_pose_level(csv_dir, ImportPosesParams())
    scenes.to_csv(csv_dir / "scenes.csv", index=False)
    (csv_dir / "demos.parquet").write_bytes((pq_dir / "demos.parquet").read_bytes())
    with pytest.raises(DatasetFormatError, match=r"both demos\.parquet and demos\.csv"):
        read_pose_level(csv_dir, ImportPosesParams())


def test_missing_dataset_is_a_clear_error(tmp_path):
    (tmp_path / "pyproject.toml").write_text("")
    (tmp_path / "benchmarks" / "x").mkdir(parents=True)
    with pytest.raises(FileNotFoundError, match=r"'nowhere' not found .*project root"):
        resolve_dataset("nowhere", tmp_path / "benchmarks" / "x")
    (tmp_path / "data").mkdir()
    assert resolve_dataset("data", tmp_path / "benchmarks" / "x") == (tmp_path / "data")


def test_stage_writes_valid_artifacts_from_a_subfolder(tmp_path, rng, monkeypatch):
    from stages import import_poses

    scenes, traj, demos = _dataset(rng)
    data = tmp_path / "poses"
    data.mkdir()
    for name, df in (("scenes", scenes), ("trajectories", traj), ("demos", demos)):
        df.to_csv(data / f"{name}.csv", index=False)
    (tmp_path / "pyproject.toml").write_text("")
    work = tmp_path / "sub" / "dir"
    work.mkdir(parents=True)
    params = {
        "paths": {"demos": "out/demos", "reports": "out/reports"},
        "import_poses": {"source": "poses", "name": "lab"},
    }
    (work / "params.yaml").write_text(yaml.safe_dump(params))
    monkeypatch.chdir(work)
    import_poses.main()
    for name, model in (("scenes", SceneRow), ("trajectories", TrajectoryRow), ("index", IndexRow)):
        io.read_table(Path("out/demos") / f"{name}.parquet", model)
    report = io.read_json("out/reports/import_poses.json")
    assert report["n_demos"] == 3 and report["excluded"] == []
    assert report["source"] == str(data)


def test_a_dataset_in_metres_declared_as_mm_is_warned_of(tmp_path, rng, monkeypatch, capsys):
    """Before, it imported 1000 times too small without a word (every error in "mm" then a
    thousandth of the truth); the warning is in the report and the stage's output, and a
    dataset in mm gets none."""
    from stages import import_poses

    scenes, traj, demos = _dataset(rng)
    assert (
        "length_unit_warning"
        not in import_pose_level(scenes, traj, demos, ImportPosesParams()).report
    )
    xyz = ["x", "y", "z"]
    metres = traj.assign(**{c: traj[c] / 1000 for c in xyz})
    scenes_m = scenes.assign(**{c: scenes[c] / 1000 for c in xyz})
    report = import_pose_level(scenes_m, metres, demos, ImportPosesParams()).report
    assert report["length_unit_warning"] == (
        "trajectories: the gripper's positions span 0.04 mm over every demo (a workspace spans "
        "hundreds): a dataset in metres? set import_poses.length_unit: m"
    )
    declared = import_pose_level(scenes_m, metres, demos, ImportPosesParams(length_unit="m"))
    assert "length_unit_warning" not in declared.report
    data = tmp_path / "poses"
    data.mkdir()
    for name, df in (("scenes", scenes_m), ("trajectories", metres), ("demos", demos)):
        df.to_csv(data / f"{name}.csv", index=False)
    (tmp_path / "pyproject.toml").write_text("")
    params = {"paths": {}, "import_poses": {"source": "poses"}}
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    monkeypatch.chdir(tmp_path)
    import_poses.main()
    assert "import_poses: warning: " in capsys.readouterr().out
    assert "length_unit_warning" in io.read_json("reports/import_poses.json")
