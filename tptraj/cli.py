"""Argument types shared by the project's command-line scripts (benchmarks, sweeps)."""

from __future__ import annotations

import argparse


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
