"""Check a recordings folder before `dvc repro`: every file read as the perception stages read
it, and every problem listed at once.

    python -m tptraj.perception.check [RAW]

RAW defaults to `paths.raw` of ./params.yaml; its `triangulate` and `fit_poses` sections give
the readers' params (pcutoff, which DLC output, truncation, the tracker's clock), their
defaults where there is no ./params.yaml. The stages stop at the first malformed file; with 40
demos that is one rerun per typo. This reads the session files, then every demo's two DLC files
and its tracker export with the same readers and checks (`read_stereo_pair`,
`read_demo_tracker`, `on_camera_frames`) and reports one line per failing file, each naming the
file, row and column. Exit status 0 when every file reads, 1 otherwise; a folder of recordings
that demos.csv does not list is noted. It does not triangulate or fit: a demo that reads may
still be dropped by the fits (counted in reports/perception.json).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from schemas.params.base import PathsParams
from schemas.params.perception import FitPosesParams, TriangulateParams
from tptraj import io
from tptraj.cli import INPUT_ERRORS, error_message, run_command
from tptraj.perception.session import (
    Session,
    on_camera_frames,
    read_demo_tracker,
    read_session,
    read_stereo_pair,
    unlisted_folders,
)

PROG = "python -m tptraj.perception.check"


def check_recordings(
    raw: str | Path, triangulate: TriangulateParams, fit_poses: FitPosesParams
) -> tuple[Session | None, list[str]]:
    """The session of `raw` (None when its session files or demos.csv do not read) and every
    problem found, one message per failing file, in demos.csv order."""
    try:
        session = read_session(raw)
    except INPUT_ERRORS as err:  # without the calibration and demos.csv no demo can be read
        return None, [error_message(err)]
    problems = []
    for demo in session.demos:
        try:
            read_stereo_pair(raw, demo, session.calibration, triangulate, session.templates)
        except INPUT_ERRORS as err:
            problems.append(error_message(err))
        try:
            on_camera_frames(read_demo_tracker(raw, demo, session.tool), fit_poses)
        except INPUT_ERRORS as err:
            problems.append(error_message(err))
    return session, problems


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("raw", nargs="?", type=Path, help="the recordings (default: paths.raw)")
    args = parser.parse_args(argv)
    raw = args.raw or Path(io.load_params("paths", PathsParams).raw)
    params = (
        io.load_params_or_defaults("triangulate", TriangulateParams),
        io.load_params_or_defaults("fit_poses", FitPosesParams),
    )
    session, problems = check_recordings(raw, *params)
    n_demos = "" if session is None else f"{len(session.demos)} demos, "
    unlisted = [] if session is None else unlisted_folders(raw, session.demos)
    if unlisted:  # perhaps on purpose (a recording left out), so a note, not a problem
        print(f"check: note: not in {Path(raw) / 'demos.csv'}, so not read: {unlisted}")
    if not problems:
        print(f"check: {raw}: {n_demos}every file reads")
        return 0
    print(f"check: {raw}: {n_demos}{len(problems)} file(s) with a problem:", file=sys.stderr)
    for problem in problems:
        print(f"  {problem}", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(run_command(PROG, main, sys.argv[1:]))
