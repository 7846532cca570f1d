"""What the project's command-line scripts share: argument types (benchmarks, sweeps) and how
a user-facing command reports a refused input."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

import numpy as np

# what a malformed or missing input raises (each message names the file, row and column);
# anything else is a bug, and keeps its traceback
INPUT_ERRORS = (ValueError, KeyError, FileNotFoundError)


def error_message(err: BaseException) -> str:
    """The message of an input error; a KeyError's str() would quote it."""
    return str(err.args[0]) if isinstance(err, KeyError) and err.args else str(err)


def run_command(prog: str, main: Callable[[list[str]], int | None], argv: list[str]) -> int:
    """`main(argv)`'s exit status (0 for None), with an input error reported in one line on
    stderr, `<prog>: error: <message>`, and status 1, as argparse reports a usage error."""
    try:
        status = main(argv)
    except INPUT_ERRORS as err:
        print(f"{prog}: error: {error_message(err)}", file=sys.stderr)
        return 1
    return 0 if status is None else status


def positive_int(text: str) -> int:
    """argparse `type=` for a count (threads, ensemble members, demos): an integer >= 1, so a
    count that cannot work is a usage error naming its flag, not a silent fallback."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {value}")
    return value


def positive_float(text: str) -> float:
    """argparse `type=` for a rate or a length: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not np.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value
