"""Benchmark: DVC's rewrite of the assembly benchmark's dvc.lock, fingerprints against file lists.

After every stage it runs, DVC loads the whole dvc.lock with ruamel's round-trip YAML,
updates that stage's entry and dumps it all (`dvc.utils.serialize.modify_yaml`). The
benchmark's stages depend on one fingerprint JSON per command (`stages.fingerprint`); this
times that round trip on the committed lock and on the lock listing the files instead (each
fingerprint dependency expanded back into one entry per file of its command's closure, with
the file's md5 and size, as DVC records them), both in the same run, and prints the ratio.

    python benchmarks/dvc_lock.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

from dvc.utils.serialize import load_yaml, modify_yaml

from tptraj.cli import positive_int
from tptraj.codedeps import PROJECT_ROOT, code_closure, fingerprint_stage_commands

BENCH = PROJECT_ROOT / "benchmarks" / "assembly"


def fingerprinted_files(lock: dict[str, Any]) -> dict[str, list[Path]]:
    """{fingerprint JSON name: the files of its command's closure}, from the fingerprint
    stage's command in `lock`."""
    _, commands = fingerprint_stage_commands(str(lock["stages"]["fingerprint"]["cmd"]))
    return {
        f"{name}.json": sorted(code_closure(command, BENCH)) for name, command in commands.items()
    }


def expand(lock_path: Path, files: dict[str, list[Path]]) -> None:
    """Rewrite `lock_path` in place: every fingerprint dependency becomes its files' entries."""
    with modify_yaml(lock_path) as lock:
        for entry in lock["stages"].values():
            deps = []
            for dep in entry.get("deps", []):
                listed = (
                    files.get(Path(dep["path"]).name) if "fingerprints" in dep["path"] else None
                )
                if listed is None:
                    deps.append(dep)
                    continue
                # a per-seed stage's paths are relative to its wdir, runs/<seed>/
                base = BENCH / "runs" / "0" if dep["path"].startswith("../../") else BENCH
                for path in listed:
                    data = path.read_bytes()
                    relative = Path(os.path.relpath(path, base)).as_posix()
                    md5 = hashlib.md5(data).hexdigest()
                    deps.append({"path": relative, "hash": "md5", "md5": md5, "size": len(data)})
            entry["deps"] = sorted(deps, key=lambda d: d["path"])


def round_trip_s(lock_path: Path, repeats: int) -> float:
    """Best of `repeats`: load, touch one entry, dump, as DVC's Lockfile.dump_stages does."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        with modify_yaml(lock_path) as lock:
            lock["stages"]["results"]["cmd"] = str(lock["stages"]["results"]["cmd"])
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=positive_int, default=3)
    args = parser.parse_args()
    committed = BENCH / "dvc.lock"
    with tempfile.TemporaryDirectory() as tmp:
        fingerprinted = Path(tmp) / "fingerprinted.lock"
        listed = Path(tmp) / "listed.lock"
        shutil.copy(committed, fingerprinted)
        shutil.copy(committed, listed)
        expand(listed, fingerprinted_files(load_yaml(committed)))
        sizes = {p.stem: p.stat().st_size for p in (fingerprinted, listed)}
        times = {p.stem: round_trip_s(p, args.repeats) for p in (listed, fingerprinted)}
    n_stages = len(load_yaml(committed)["stages"])
    for kind in ("listed", "fingerprinted"):
        print(
            f"{kind:>13}: {sizes[kind] / 1e3:6.1f} kB, round trip {times[kind]:5.2f} s, "
            f"x {n_stages} stages = {times[kind] * n_stages / 60:4.1f} min per full run"
        )
    print(f"ratio listed / fingerprinted: {times['listed'] / times['fingerprinted']:.2f}")


if __name__ == "__main__":
    main()
