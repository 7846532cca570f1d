"""Write runs/<seed>/params.yaml for one seed of the benchmark (stage `params@<seed>`).

Usage (from benchmarks/assembly): python seed_params.py <seed>
The per-seed file is the benchmark's params.yaml with `import_poses.assembly.seed` and
`.manifest` filled in; every section is validated before it is written.
"""

from __future__ import annotations

import sys
from pathlib import Path

import yaml

from schemas.params.benchmark import BenchmarkParams
from schemas.params.sections import SECTIONS
from tptraj import io
from tptraj.benchmark import seed_params


def main(argv: list[str]) -> None:
    if len(argv) != 1 or not argv[0].lstrip("-").isdigit():
        raise SystemExit(f"usage: python seed_params.py <seed>, got {argv}")
    bench = io.read_params_file("params.yaml")
    out = seed_params(bench, int(argv[0]))
    for section, model in SECTIONS.items():
        if section in out:
            model.model_validate(out[section])
    runs = BenchmarkParams.model_validate(out["benchmark"]).runs
    target = Path(runs) / argv[0] / "params.yaml"
    with io.atomic_open(target, "w", encoding="utf-8") as handle:
        yaml.safe_dump(out, handle, sort_keys=False)
    print(f"seed_params: wrote {target}")


if __name__ == "__main__":
    main(sys.argv[1:])
