"""Score every benchmark model of one seed under the upstream protocol (stage `score@<seed>`).

Runs in runs/<seed>/ (DVC wdir). Ground truth = the imported test trajectories
(`${paths.demos}`: raw, padded to the task's upstream length, before any preprocessing);
each trained model (`${paths.models}/<name>`) predicts them open-loop from the test scenes,
in world mm. Writes `${paths.reports}/assembly_scores.json`: ADE and NDQ per model and demo.
"""

from __future__ import annotations

from pathlib import Path

from schemas.params.base import PathsParams
from schemas.params.benchmark import BenchmarkParams
from schemas.params.importer import ImportPosesParams
from tptraj import io
from tptraj.benchmark import demo_scores
from tptraj.data import DemoSet
from tptraj.models.protocol import load_model


def main() -> None:
    paths = io.load_params("paths", PathsParams)
    bench = io.load_params("benchmark", BenchmarkParams)
    imp = io.load_params("import_poses", ImportPosesParams)
    test = DemoSet.read(paths.demos).split("test")
    if len(test) == 0:
        raise ValueError(f"{paths.demos}: no test demos to score")
    assert test.trajectories is not None
    orientation = dict(zip(test.index["demo_id"], test.index["has_orientation"], strict=True))
    tasks = dict(zip(test.index["demo_id"], test.index["task"], strict=True))
    rows = []
    for name in bench.models:
        directory = Path(paths.models) / name
        if not (directory / "config.json").is_file():
            raise FileNotFoundError(f"{directory}: no trained model {name!r} (config.json)")
        model = load_model(directory)
        pred = model.predict(test.without_trajectories())
        scores = demo_scores(pred, test.trajectories, orientation)
        for rec in scores.to_dict("records"):
            ndq = rec["ndq"]
            rows.append(
                {
                    "model": name,
                    "task": tasks[rec["demo_id"]],
                    "seed": imp.assembly.seed,
                    "demo_id": rec["demo_id"],
                    "n_steps": int(rec["n_steps"]),
                    "ade_mm": float(rec["ade_mm"]),
                    "ndq": None if ndq != ndq else float(ndq),
                }
            )
    io.write_json(
        {
            "manifest": imp.assembly.manifest,
            "seed": imp.assembly.seed,
            "ground_truth": f"{paths.demos} test split (padded, not preprocessed)",
            "scores": rows,
        },
        Path(paths.reports) / "assembly_scores.json",
    )
    print(f"score: seed {imp.assembly.seed}: {len(rows)} (model, test demo) scores")


if __name__ == "__main__":
    main()
