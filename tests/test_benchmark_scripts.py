"""The speed benchmarks' command lines refuse counts that cannot work, naming the flag."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    ("script", "flag"),
    [
        ("perception.py", "--threads"),
        ("perception.py", "--reference-demos"),
        ("transformer.py", "--threads"),
        ("dtw.py", "--repeats"),
        ("simulate_lab.py", "--repeats"),
    ],
)
def test_counts_below_one_are_refused_before_any_work(script: str, flag: str) -> None:
    # before: --threads 0 reached torch / OpenCV, and --reference-demos 0 timed a reference of
    # no work, so the printed speed-up ratios were 0, instead of a usage error; --repeats 0
    # ended in min() of an empty list (simulate_lab.py) or timed nothing (dtw.py)
    done = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / script), flag, "0"],
        capture_output=True,
        text=True,
        check=False,
        cwd=ROOT,
        timeout=120,
    )
    assert done.returncode == 2, done.stderr
    assert f"{flag}: expected an integer >= 1, got 0" in done.stderr
