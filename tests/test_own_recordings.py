"""README "Bring your own recordings": `paths.raw` set to a folder of recordings, in a temporary
git+DVC copy of the project. The perception stages read that folder, and `simulate` (still in
the DAG) never writes it: DVC deletes a stage's outputs before running it, so a simulator
writing `paths.raw` would wipe the recordings."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml

from tests.test_pipeline_e2e import dvc, make_tiny_project, stages_run

pytestmark = pytest.mark.slow


def contents(folder: Path) -> dict[Path, bytes]:
    return {p.relative_to(folder): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_simulate_never_writes_the_recordings_the_perception_stages_read(tmp_path: Path) -> None:
    tiny_project = make_tiny_project(tmp_path / "proj")
    first = dvc("repro", "triangulate", cwd=tiny_project)
    assert {"simulate", "triangulate"} <= stages_run(first), first
    markers = (tiny_project / "data/markers.parquet").read_bytes()

    recordings = tiny_project / "recordings"
    shutil.copytree(tiny_project / "data/raw", recordings)
    (recordings / "NOTES.txt").write_text("session notes, not a simulator output\n")
    mine = contents(recordings)
    params_file = tiny_project / "params.yaml"
    params = yaml.safe_load(params_file.read_text())
    params["paths"]["raw"] = "recordings"
    params_file.write_text(yaml.safe_dump(params, sort_keys=False))

    switched = dvc("repro", "triangulate", cwd=tiny_project)
    assert stages_run(switched) == {"triangulate"}, switched
    # the same recordings, read from the new folder, give the same markers
    assert (tiny_project / "data/markers.parquet").read_bytes() == markers
    forced = dvc("repro", "--force", "--single-item", "simulate", cwd=tiny_project)
    assert stages_run(forced) == {"simulate"}, forced
    assert contents(recordings) == mine
    assert (tiny_project / "data/raw/demos.csv").exists()
