"""evaluate: every model of params `models` predicts every test scene; one scoreboard.

    python -m stages.evaluate

Reads the fitted models (`${paths.models}/<name>/`, fit times from the train stage's
`${paths.models}/checkpoints/<name>/run.json`), the normalised test split + stats (the
requests) and the DTW-aligned trajectories (`${paths.aligned}`, world-unit ground truth).
Writes `${paths.eval}/metrics.json`, `predictions.parquet`, `ade.csv` and `plots/*.png`, and
prints the scoreboard. Never branches on a model's name: it loops over the registry.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from schemas.contract import validate_frame
from schemas.eval import AdeRow, MetricsFile, PredictionRow
from schemas.params.base import PathsParams
from schemas.params.evaluate import EvaluateParams
from tptraj import io
from tptraj.data import DemoSet, read_stats
from tptraj.metrics import ade_table, evaluate_models, scoreboard
from tptraj.models.protocol import load_fitted
from tptraj.plots import evaluation_figures


def main() -> None:
    paths = io.load_params("paths", PathsParams)
    params = io.load_params("evaluate", EvaluateParams)
    names = list(io.read_params_file().get("models") or {})
    if not names:
        raise ValueError("params.yaml: section 'models' lists no model to evaluate")
    models, times = load_fitted(Path(paths.models), names)

    stats = read_stats(Path(paths.normalised) / "stats.json")
    request = DemoSet.read(paths.normalised, stats, with_trajectories=False).split("test")
    if len(request) == 0:
        raise ValueError(f"{paths.normalised}/index.parquet: no demo has split 'test'")
    aligned = DemoSet.read(paths.aligned)
    truth = aligned.select(request.demo_ids)

    predictions, metrics = evaluate_models(models, request, truth, times)
    table = ade_table(metrics)
    validate_frame(table, AdeRow, "ade.csv")

    out = Path(paths.eval)
    io.write_table(
        predictions[list(PredictionRow.model_fields)], PredictionRow, out / "predictions.parquet"
    )
    io.write_record(MetricsFile.model_validate(metrics), out / "metrics.json")
    with io.atomic_open(out / "ade.csv", "w", encoding="utf-8", newline="") as handle:
        table.to_csv(handle, index=False, float_format="%.4f")
    figures = evaluation_figures(
        predictions, truth, aligned, table, params.n_plot_demos, np.random.default_rng(params.seed)
    )
    io.write_figures(figures, out / "plots", params.dpi)
    print(scoreboard(metrics))


if __name__ == "__main__":
    main()
