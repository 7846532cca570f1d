"""Atomic, schema-checked artifact I/O."""

from __future__ import annotations

import json
import os
import re
import stat
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml

from schemas.contract import ContractError
from schemas.demos import SceneRow, TrajectoryRow
from schemas.params.base import SceneParams
from schemas.params.importer import ImportPosesParams
from schemas.prep_reports import StatsFile
from tests.test_contract import trajectory
from tptraj import io
from tptraj.prep.normalise import NormStats


def test_round_trip(tmp_path: Path) -> None:
    df = trajectory()
    io.write_table(df, TrajectoryRow, tmp_path / "t.parquet")
    back = io.read_table(tmp_path / "t.parquet", TrajectoryRow)
    pd.testing.assert_frame_equal(back, df, check_dtype=False)


def test_same_data_same_bytes(tmp_path: Path) -> None:
    io.write_table(trajectory(), TrajectoryRow, tmp_path / "a.parquet")
    io.write_table(trajectory(), TrajectoryRow, tmp_path / "b.parquet")
    assert (tmp_path / "a.parquet").read_bytes() == (tmp_path / "b.parquet").read_bytes()


def test_interrupted_write_keeps_old_artifact(tmp_path: Path, monkeypatch) -> None:
    target = tmp_path / "t.parquet"
    io.write_table(trajectory(), TrajectoryRow, target)
    before = target.read_bytes()

    def boom(*args, **kwargs):
        Path(args[1]).write_bytes(b"partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(pq, "write_table", boom)
    with pytest.raises(KeyboardInterrupt):
        io.write_table(trajectory(3), TrajectoryRow, target)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.parquet"]


def test_invalid_table_is_not_written(tmp_path: Path) -> None:
    with pytest.raises(ContractError):
        io.write_table(trajectory().assign(x=float("nan")), TrajectoryRow, tmp_path / "t.parquet")
    assert not (tmp_path / "t.parquet").exists()


def test_reader_checks_schema_name_first(tmp_path: Path) -> None:
    io.write_table(trajectory(), TrajectoryRow, tmp_path / "t.parquet")
    with pytest.raises(ContractError, match="written as TrajectoryRow v1, expected SceneRow"):
        io.read_table(tmp_path / "t.parquet", SceneRow)


def test_reader_rejects_foreign_parquet(tmp_path: Path) -> None:
    pq.write_table(pa.Table.from_pandas(trajectory()), tmp_path / "f.parquet")
    with pytest.raises(ContractError, match="no tptraj schema metadata"):
        io.read_table(tmp_path / "f.parquet", TrajectoryRow)


def test_reader_accepts_large_string(tmp_path: Path) -> None:
    from schemas.contract import arrow_schema

    schema = arrow_schema(TrajectoryRow)
    idx = schema.get_field_index("demo_id")
    schema = schema.set(idx, pa.field("demo_id", pa.large_string(), nullable=False))
    table = pa.Table.from_pandas(trajectory(), schema=schema, preserve_index=False)
    pq.write_table(table, tmp_path / "l.parquet")
    assert len(io.read_table(tmp_path / "l.parquet", TrajectoryRow)) == 8


def test_json_atomic_and_sorted(tmp_path: Path) -> None:
    io.write_json({"b": 1, "a": [1.5]}, tmp_path / "r.json")
    assert (tmp_path / "r.json").read_text() == '{\n  "a": [\n    1.5\n  ],\n  "b": 1\n}\n'


def test_json_records_round_trip_and_name_the_bad_entry(tmp_path: Path) -> None:
    stats = StatsFile(mean=[1.0, 2.0, 3.0], scale=2.0, units="mm", rule="z-score")
    io.write_record(stats, tmp_path / "stats.json")
    assert io.read_record(tmp_path / "stats.json", StatsFile) == stats
    assert NormStats.from_record(stats) == NormStats((1.0, 2.0, 3.0), 2.0)
    bad = tmp_path / "bad.json"
    for text, message in [
        ('{"mean": [1, 2], "scale": 2, "units": "mm", "rule": "r"}', r"'mean': List should have"),
        ('{"mean": [1, 2, 3], "scale": -2, "units": "mm", "rule": "r"}', r"'scale': Input should"),
        ('{"mean": [1, 2, 3], "scale": 2, "units": "m", "rule": "r"}', r"'units': Input should"),
        ('{"mean": [1, 2, 3], "scale": 2, "units": "mm", "rule": "r", "x": 1}', r"'x': Extra"),
    ]:
        bad.write_text(text)
        with pytest.raises(ValueError, match=re.escape(str(bad)) + ": " + message):
            io.read_record(bad, StatsFile)
    with pytest.raises(FileNotFoundError, match="expected a StatsFile"):
        io.read_record(tmp_path / "absent.json", StatsFile)
    with pytest.raises(ValueError, match="scale"):  # a dict is checked the same way
        NormStats.from_json({"mean": [1, 2, 3], "scale": 0, "units": "mm", "rule": "r"})


def test_atomic_writes_get_the_permissions_a_plain_open_would(tmp_path: Path, monkeypatch) -> None:
    # mkstemp makes 0o600 files; an artifact must be as readable as open(path, "w") makes it
    set_umask = os.umask  # the test's own, kept past the patch below
    old = set_umask(0o027)
    try:
        # setting the process-wide umask, even briefly, races with other threads' writes
        monkeypatch.setattr(os, "umask", lambda mask: pytest.fail(f"os.umask({mask:#o}) called"))
        io.write_json({"a": 1}, tmp_path / "new.json")
        assert stat.S_IMODE((tmp_path / "new.json").stat().st_mode) == 0o640
        existing = tmp_path / "existing.json"
        existing.write_text("{}")
        existing.chmod(0o604)
        io.write_json({"a": 2}, existing)
        assert stat.S_IMODE(existing.stat().st_mode) == 0o604
        assert existing.read_text() == '{\n  "a": 2\n}\n'
        # a non-root write clears set-id bits; the rename keeps every other permission bit
        existing.chmod(0o6754)
        io.write_json({"a": 3}, existing)
        assert stat.S_IMODE(existing.stat().st_mode) == 0o754
    finally:
        set_umask(old)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["existing.json", "new.json"]


def test_a_writer_that_replaces_the_temporary_file_still_leaves_the_mode_of_open(
    tmp_path: Path,
) -> None:
    """safetensors' save_file (the models' weights and checkpoints) writes its own 0o600 file
    over the temporary one; the artifact gets the mode a plain open(path, "w") gives."""
    from safetensors.numpy import save_file

    set_umask = os.umask
    old = set_umask(0o022)
    try:
        plain = tmp_path / "plain"
        plain.write_bytes(b"")
        target = tmp_path / "weights.safetensors"
        with io.atomic_path(target, ".safetensors") as tmp:
            save_file({"w": np.zeros(3)}, str(tmp))
            assert stat.S_IMODE(tmp.stat().st_mode) == 0o600, "the writer this test is about"
        assert stat.S_IMODE(target.stat().st_mode) == stat.S_IMODE(plain.stat().st_mode) == 0o644
        target.chmod(0o640)
        with io.atomic_path(target, ".safetensors") as tmp:
            save_file({"w": np.ones(3)}, str(tmp))
        assert stat.S_IMODE(target.stat().st_mode) == 0o640
    finally:
        set_umask(old)


def test_atomic_write_picks_another_temporary_name_when_one_is_taken(
    tmp_path: Path, monkeypatch
) -> None:
    taken = tmp_path / ".r.json.aaaa.tmp"
    taken.write_text("another writer's")
    names = iter(["aaaa", "bbbb"])
    monkeypatch.setattr(io.secrets, "token_hex", lambda n: next(names))
    io.write_json({"a": 1}, tmp_path / "r.json")
    assert json.loads((tmp_path / "r.json").read_text()) == {"a": 1}
    assert taken.read_text() == "another writer's"  # O_EXCL: never opened, never removed
    monkeypatch.setattr(io.secrets, "token_hex", lambda n: "aaaa")
    with pytest.raises(FileExistsError, match=r"atomic write of .*r\.json: 100 random"):
        io.write_json({"a": 2}, tmp_path / "r.json")
    assert json.loads((tmp_path / "r.json").read_text()) == {"a": 1}


def test_params_unknown_key_rejected(tmp_path: Path) -> None:
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump({"scene": {"up_axis": "y", "bogus": 1}}))
    with pytest.raises(ValueError, match=r"params 'scene.bogus': Extra inputs"):
        io.load_params("scene", SceneParams, path)
    # a misspelt key names the closest known one, in a nested section too
    path.write_text(yaml.safe_dump({"scene": {"up_axs": "y"}}))
    with pytest.raises(ValueError, match=r"'scene.up_axs': .*; did you mean 'up_axis'\? known"):
        io.load_params("scene", SceneParams, path)
    path.write_text(yaml.safe_dump({"import_poses": {"assembly": {"manifst": "n5_v3t3"}}}))
    with pytest.raises(
        ValueError,
        match=r"'import_poses.assembly.manifst': .*; did you mean 'manifest'\? known keys: "
        r"manifest, seed, drop_objects",
    ):
        io.load_params("import_poses", ImportPosesParams, path)
    path.write_text(yaml.safe_dump({"scene": {"up_axis": "w"}}))
    with pytest.raises(ValueError, match=r"params 'scene.up_axis'"):
        io.load_params("scene", SceneParams, path)


def test_params_entry_of_a_section(tmp_path: Path) -> None:
    # "models.<name>" as the train stage reads a model's config: an empty entry is its defaults
    path = tmp_path / "params.yaml"
    path.write_text("models:\n  lab: {up_axis: z}\n  empty:\n  bad: {up_axis: w}\n")
    assert io.load_params("models.lab", SceneParams, path).up_axis == "z"
    assert io.load_params("models.empty", SceneParams, path) == SceneParams()
    with pytest.raises(ValueError, match=r"params 'models.bad.up_axis'"):
        io.load_params("models.bad", SceneParams, path)
    with pytest.raises(
        KeyError, match=r"'models.other' is missing \(known: \['bad', 'empty', 'lab'\]\)"
    ):
        io.load_params("models.other", SceneParams, path)
    with pytest.raises(KeyError, match=r"params section 'scene' is missing"):
        io.load_params("scene.up_axis", SceneParams, path)
    path.write_text("models:\n")
    with pytest.raises(KeyError, match=r"'models.lab' is missing \(known: \[\]\)"):
        io.load_params("models.lab", SceneParams, path)
    path.write_text("models:\n  2: {}\n  lab: {}\n")  # an int key beside str ones
    with pytest.raises(KeyError, match=r"'models.x' is missing \(known: \['2', 'lab'\]\)"):
        io.load_params("models.x", SceneParams, path)
