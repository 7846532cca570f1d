"""train@<model>: fit one registered model on the prepared data and save it.

    python -m stages.train <model_name>

Reads `paths`, `train`, `scene` and `models.<model_name>` (the registered model of that name,
or the one the entry's `class` names; validated by the model's config class), the normalised
data (val split, stats) and, for models that train on augmentation, the
augmented train split. Writes `${paths.models}/<name>/` (the fitted model), `…/checkpoints/<name>/`
(`run.json`; iterative models' checkpoints, kept so an interrupted run resumes) and
`${paths.dvclive}/<name>/` (per-epoch metrics, the fit time of every model).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from dvclive import Live

from schemas.params.base import PathsParams, SceneParams
from schemas.params.train import TrainParams
from schemas.runs import RunRecord
from tptraj import io
from tptraj.data import DemoSet, read_stats
from tptraj.models.protocol import FitContext, check_scene_axis, model_config


def main(argv: list[str]) -> None:
    if len(argv) != 1:
        raise SystemExit("usage: python -m stages.train <model_name>")
    name = argv[0]
    paths = io.load_params("paths", PathsParams)
    params = io.load_params("train", TrainParams)
    model_class, config = model_config(name)  # the registered `name`, or the entry's `class`
    check_scene_axis(name, config, io.load_params("scene", SceneParams).up_axis)

    stats = read_stats(Path(paths.normalised) / "stats.json")
    normalised = DemoSet.read(paths.normalised, stats)
    source = paths.augmented if model_class.trains_on_augmented else paths.normalised
    train = DemoSet.read(source, stats).split("train")
    val = normalised.split("val")
    if len(train) == 0:
        raise ValueError(f"{source}/index.parquet: no demo has split 'train'")

    torch = sys.modules.get("torch")  # imported by the torch models' modules only
    if torch is not None:
        torch.set_num_threads(params.threads)
    run_dir = Path(paths.models) / "checkpoints" / name
    with Live(str(Path(paths.dvclive) / name), dvcyaml=None, save_dvc_exp=False) as live:
        started = time.perf_counter()
        model = model_class(config).fit(
            train,
            val if len(val) else None,
            np.random.default_rng(params.seed),
            FitContext(run_dir=run_dir, live=live, progress=params.progress),
        )
        # a resumed fit counts the training time of the runs it continues, so fit_s is the
        # model's training cost whether or not the run was interrupted
        fit_s = time.perf_counter() - started + model.resumed_s_
        # one-shot models leave no curve: their fit time becomes the one point of their plot
        live.log_metric("fit_s", fit_s, plot=live.step == 0)
    model.save(Path(paths.models) / name)
    run_dir.mkdir(parents=True, exist_ok=True)
    record = RunRecord(
        model=name,
        fit_s=fit_s,
        resumed_s=model.resumed_s_,
        task_fit_s=model.fit_seconds_,
        seed=params.seed,
        train_source=source,
        n_train=len(train),
        n_val=len(val),
    )
    io.write_record(record, run_dir / "run.json")
    print(
        f"train@{name}: {len(train)} train / {len(val)} val demos, fit {fit_s:.1f} s "
        f"-> {Path(paths.models) / name}"
    )


if __name__ == "__main__":
    main(sys.argv[1:])
