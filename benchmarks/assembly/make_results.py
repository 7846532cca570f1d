"""Aggregate the per-seed scores and write results.json + RESULTS.md (stage `results`).

Runs in benchmarks/assembly. Reads runs/<seed>/${paths.reports}/assembly_scores.json for every
`benchmark.seeds`, aggregates them per `tptraj.benchmark.aggregate` (the upstream protocol),
records what the models chose on the validation demos (an ensemble's `hull_choice.json`)
and renders the table next to the published numbers of the dataset's published_results.json.
RESULTS.md is only ever written by this script.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from schemas.params.base import PathsParams
from schemas.params.benchmark import BenchmarkParams
from schemas.params.importer import ImportPosesParams
from schemas.runs import HullChoiceRecord
from tptraj import io
from tptraj.benchmark import aggregate, render_results
from tptraj.importers import resolve_dataset


def main() -> None:
    bench = io.load_params("benchmark", BenchmarkParams)
    paths = io.load_params("paths", PathsParams)
    imp = io.load_params("import_poses", ImportPosesParams)
    models = io.read_params_file()["models"]  # recorded so that runs can be compared later
    dataset = resolve_dataset(imp.source, Path.cwd())
    rows = []
    for seed in bench.seeds:
        path = Path(bench.runs) / str(seed) / paths.reports / "assembly_scores.json"
        scores = io.read_json(path)
        if scores["manifest"] != bench.manifest or int(scores["seed"]) != seed:
            raise ValueError(
                f"{path}: scores of {scores['manifest']} seed {scores['seed']}, "
                f"expected {bench.manifest} seed {seed}"
            )
        rows.extend(scores["scores"])
    # what a model chose on the validation demos after training (an ensemble's hull residual)
    choices: dict[str, dict[str, float]] = {}
    for name in models:
        for seed in bench.seeds:
            path = Path(bench.runs) / str(seed) / paths.models / name / HullChoiceRecord.FILE
            if path.exists():
                record = io.read_record(path, HullChoiceRecord)
                choices.setdefault(name, {})[str(seed)] = record.position_residual
    per_demo = pd.DataFrame(rows)
    per_demo["ndq"] = per_demo["ndq"].astype(float)
    splits = io.read_json(dataset / "splits.json")
    k = int(splits["files"][bench.manifest]["meta"]["num_train"])
    results = {
        "models": aggregate(per_demo),
        "meta": {
            "manifest": bench.manifest,
            "k_train": k,
            "seeds": list(bench.seeds),
            "protocol": "published_results.json -> protocol; open-loop prediction "
            "from the initial ZED scene",
            "models": models,
            "hull_position_residual": choices,
        },
    }
    io.write_json(results, bench.results_json)
    published = io.read_json(dataset / "published_results.json")
    text = render_results(results, published, bench.manifest, k)
    with io.atomic_open(bench.results_md, "w", encoding="utf-8", newline="") as handle:
        handle.write(text)
    print(f"results: wrote {bench.results_json} and {bench.results_md}")


if __name__ == "__main__":
    main()
