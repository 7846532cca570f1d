"""`python -m tptraj.perception.check`: every problem of a recordings folder, listed at once."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import pytest

from schemas.params.perception import FitPosesParams, TriangulateParams
from tptraj.perception.check import check_recordings, main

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
