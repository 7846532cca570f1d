"""`python -m tptraj.perception.check`: every problem of a recordings folder, listed at once."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import pytest
import yaml

from schemas.params.perception import FitPosesParams, TriangulateParams
from stages.triangulate import main as triangulate
from tptraj import io
from tptraj.cli import run_command
from tptraj.perception.check import PROG, check_recordings, main

PARAMS = (TriangulateParams(), FitPosesParams())


@pytest.fixture
def raw(small_lab: Any, tmp_path: Path) -> Path:
    """A copy of the small synthetic lab's recordings (10 demos per task)."""
    return Path(shutil.copytree(small_lab.raw, tmp_path / "raw"))


def _cells_replaced(path: Path, line: int, column: int, value: str) -> str:
    """The text of `path` with the cell at `line`, `column` (both from 1) set to `value`."""
    lines = path.read_text().splitlines(keepends=True)
    cells = lines[line - 1].split(",")
    cells[column - 1] = value
    lines[line - 1] = ",".join(cells)
    return "".join(lines)


def test_a_clean_folder_reads(raw: Path, capsys: pytest.CaptureFixture[str]) -> None:
    session, problems = check_recordings(raw, *PARAMS)
    assert session is not None and len(session.demos) == 30 and problems == []
    assert main([str(raw)]) == 0
    assert capsys.readouterr().out == f"check: {raw}: 30 demos, every file reads\n"


def test_every_failing_file_is_listed_in_one_run(
    raw: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The stages stop at the first of these; the check names all three, in demos.csv order,
    each with its file, row and column."""
    demos = sorted(p.name for p in raw.iterdir() if (p / "left.csv").exists())
    bad_cell, no_tracker, semicolons = demos[1], demos[12], demos[25]
    cells = _cells_replaced(raw / bad_cell / "left.csv", line=7, column=2, value="abc")
    (raw / bad_cell / "left.csv").write_text(cells)
    (raw / no_tracker / "gripper.csv").unlink()
    right = raw / semicolons / "right.csv"
    right.write_text(right.read_text().replace(",", ";"))
    session, problems = check_recordings(raw, *PARAMS)
    assert session is not None and len(session.demos) == 30
    assert problems == [
        f"{raw / bad_cell / 'left.csv'}: row 7 column 2: expected a number, an empty cell or "
        "NaN, got 'abc'",
        f"{raw / no_tracker}: expected gripper.csv or one LabVIEW .txt log, found []",
        f"{right}: row 1: the values are separated by ';', expected ',' (a spreadsheet set to "
        "a language with decimal commas saves CSV so: export it with ',' between values and "
        "'.' as the decimal point)",
    ]
    assert main([str(raw)]) == 1
    err = capsys.readouterr().err.splitlines()
    assert err[0] == f"check: {raw}: 30 demos, 3 file(s) with a problem:"
    assert err[1:] == [f"  {p}" for p in problems]


def test_a_session_that_does_not_read_is_the_one_problem(raw: Path) -> None:
    demos_csv = raw / "demos.csv"
    demos_csv.write_text(demos_csv.read_text().replace("demo_id", "demo", 1))
    session, problems = check_recordings(raw, *PARAMS)
    assert session is None and len(problems) == 1
    assert problems[0].startswith(f"{demos_csv}: row 1: expected header demo_id,task,")


def test_a_folder_that_demos_csv_does_not_list_is_reported(
    raw: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A forgotten demos.csv row: before, the folder was never read and nothing said so. Now
    the check notes it and the triangulate stage reports and prints it; a folder without a
    CSV or text file (videos, say) and session/ are not recordings."""
    demos_csv = raw / "demos.csv"
    lines = demos_csv.read_text().splitlines(keepends=True)
    forgotten = lines[3].split(",")[0]
    demos_csv.write_text("".join(lines[:3] + lines[4:]))
    (raw / "videos").mkdir()
    (raw / "videos" / "left.mp4").write_bytes(b"")
    assert main([str(raw)]) == 0
    assert capsys.readouterr().out.splitlines() == [
        f"check: note: not in {demos_csv}, so not read: ['{forgotten}']",
        f"check: {raw}: 29 demos, every file reads",
    ]
    root = Path(__file__).resolve().parents[1]
    params = yaml.safe_load((root / "params.yaml").read_text())
    params["paths"] = {**params["paths"], "raw": str(raw), "reports": "reports"}
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    monkeypatch.chdir(tmp_path)
    triangulate()
    assert io.read_json("reports/triangulate.json")["unlisted_folders"] == [forgotten]
    out = capsys.readouterr().out
    assert f"triangulate: not in {demos_csv}, so not read: ['{forgotten}']" in out


def test_a_missing_folder_or_bad_params_is_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "recordings"
    session, problems = check_recordings(missing, *PARAMS)
    assert session is None
    assert problems == [
        f"{missing}: recordings folder not found (params 'paths.raw': expected a folder with "
        "demos.csv, session/ and one folder per demo, docs/architecture.md §3)"
    ]
    monkeypatch.chdir(tmp_path)
    Path("params.yaml").write_text(yaml.safe_dump({"triangulate": {"pcutof": 0.5}}))
    assert run_command(PROG, main, [str(missing)]) == 1
    assert capsys.readouterr().err == (
        "python -m tptraj.perception.check: error: params.yaml: params 'triangulate.pcutof': "
        "Extra inputs are not permitted (got 0.5); did you mean 'pcutoff'? known keys: "
        f"{', '.join(TriangulateParams.model_fields)}\n"
    )
