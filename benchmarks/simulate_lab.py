"""Benchmark: generate and write the default synthetic lab (3 tasks × 40 demos).

    python -m benchmarks.simulate_lab [--repeats 2]

Goal (issue 2): default generation ≤ 30 s on 2 cores. Prints the best-of-`repeats` time of
`simulate_lab` (in memory) and of `write_lab` (to a temporary directory), their ratio to the
goal, the ratio of writing to generating (measured in the same run), and the bytes written.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from schemas.params.simulate import SimulateParams
from tptraj.cli import positive_int
from tptraj.sim.lab import simulate_lab, write_lab

GOAL_S = 30.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=positive_int, default=2)
    args = parser.parse_args()
    params = SimulateParams()
    gen, write = [], []
    sizes: dict[str, int] = {}
    for _ in range(args.repeats):
        start = time.perf_counter()
        lab = simulate_lab(params, np.random.default_rng(params.seed))
        gen.append(time.perf_counter() - start)
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            sizes = write_lab(lab, Path(tmp) / "raw", Path(tmp) / "truth")
            write.append(time.perf_counter() - start)
    g, w = min(gen), min(write)
    n = len(lab.demos)
    print(f"simulate_lab: {g:.2f} s for {n} demos ({1000 * g / n:.1f} ms/demo)")
    print(f"write_lab:    {w:.2f} s  (write/generate = {w / g:.2f})")
    print(f"total:        {g + w:.2f} s = {(g + w) / GOAL_S:.2f} × the {GOAL_S:.0f} s goal")
    for path, size in sizes.items():
        print(f"bytes {Path(path).name}: {size / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
