stages:
  simulate:
    cmd: python -m stages.simulate
    deps:
      - stages/__init__.py
      - stages/simulate.py
      - tptraj/sim
      - tptraj/geometry.py
      - tptraj/io.py
      - tptraj/opencv_json.py
      - schemas/__init__.py
      - schemas/contract.py
      - schemas/demos.py
      - schemas/params/base.py
      - schemas/params/simulate.py
      - schemas/truth.py
    params:
      - simulate
      - scene.up_axis
    outs:
      - ${paths.raw}
      - ${paths.truth}
    plots:
      - ${paths.reports}/simulate.png:
          cache: false
    metrics:
      - ${paths.reports}/simulate.json:
          cache: false
  triangulate:
    cmd: python -m stages.triangulate
    deps:
      - stages/__init__.py
      - stages/triangulate.py
      - tptraj/perception
      - tptraj/geometry.py
      - tptraj/io.py
      - tptraj/opencv_json.py
      - schemas/__init__.py
      - schemas/contract.py
      - schemas/demos.py
      - schemas/markers.py
      - schemas/params/base.py
      - schemas/params/perception.py
      - schemas/perception_reports.py
      - ${paths.raw}
    params:
      - triangulate
    outs:
      - ${paths.markers}
    metrics:
      - ${paths.reports}/triangulate.json:
          cache: false
  fit_poses:
    cmd: python -m stages.fit_poses
    deps:
      - stages/__init__.py
      - stages/fit_poses.py
      - tptraj/perception
      - tptraj/data.py
      - tptraj/prep/normalise.py
      - tptraj/geometry.py
      - tptraj/io.py
      - tptraj/opencv_json.py
      - schemas/__init__.py
      - schemas/contract.py
      - schemas/demos.py
      - schemas/markers.py
      - schemas/params/base.py
      - schemas/params/perception.py
      - schemas/perception_reports.py
      - schemas/prep_reports.py
      - ${paths.markers}
      - ${paths.raw}
    params:
      - fit_poses
    outs:
      - ${paths.demos}
    metrics:
      - ${paths.reports}/perception.json:
          cache: false
  filter:
    cmd: python -m stages.filter
    deps:
      - stages/__init__.py
      - stages/filter.py
      - tptraj/prep/outliers.py
      - tptraj/prep/normalise.py
      - tptraj/data.py
      - tptraj/io.py
      - schemas/__init__.py
      - schemas/contract.py
      - schemas/demos.py
      - schemas/params/base.py
      - schemas/params/prep.py
      - schemas/prep_reports.py
      - ${paths.demos}
      # perception's flagged demos; the filter treats a missing file as "none flagged"
      - ${paths.reports}/perception.json
    params:
      - filter
    outs:
      - ${paths.filtered}
    metrics:
      - ${paths.reports}/filter.json:
          cache: false
  align:
    cmd: python -m stages.align
    deps:
      - stages/__init__.py
      - stages/align.py
      - tptraj/prep/align.py
      - tptraj/prep/dtw.py
      - tptraj/prep/normalise.py
      - tptraj/geometry.py
      - tptraj/data.py
      - tptraj/io.py
      - schemas/__init__.py
      - schemas/contract.py
      - schemas/demos.py
      - schemas/params/base.py
      - schemas/params/prep.py
      - schemas/prep_reports.py
      - ${paths.filtered}
    params:
      - align
    outs:
      - ${paths.aligned}
    metrics:
      - ${paths.reports}/align.json:
          cache: false
  normalise:
    cmd: python -m stages.normalise
    deps:
      - stages/__init__.py
      - stages/normalise.py
      - tptraj/prep/normalise.py
      - tptraj/data.py
      - tptraj/io.py
      - schemas/__init__.py
      - schemas/contract.py
      - schemas/demos.py
      - schemas/params/base.py
      - schemas/params/prep.py
      - schemas/prep_reports.py
      - ${paths.aligned}
    params:
      - normalise
    outs:
      - ${paths.normalised}
  augment:
    cmd: python -m stages.augment
    deps:
      - stages/__init__.py
      - stages/augment.py
      - tptraj/prep/augment.py
      - tptraj/prep/normalise.py
      - tptraj/geometry.py
      - tptraj/data.py
      - tptraj/io.py
      - schemas/__init__.py
      - schemas/contract.py
      - schemas/demos.py
      - schemas/params/base.py
      - schemas/params/prep.py
      - schemas/prep_reports.py
      - ${paths.normalised}
    params:
      - augment
      - scene.up_axis
    outs:
      - ${paths.augmented}
  train:
    # train@<model> for every entry of params `models`; a model refits when its own entry,
    # `train`, the code or the data change. Every model writes all three outputs: the fitted
    # model, its checkpoint dir (persist: an interrupted run resumes; run.json for all) and
    # its DVCLive dir (per-epoch curves of iterative models, the fit time of one-shot ones).
    foreach: ${models}
    do:
      cmd: python -m stages.train ${key}
      deps:
        - stages/__init__.py
        - stages/train.py
        - tptraj/models
        - tptraj/prep/normalise.py
        - tptraj/data.py
        - tptraj/geometry.py
        - tptraj/io.py
        - tptraj/metrics.py
        - schemas/__init__.py
        - schemas/contract.py
        - schemas/demos.py
        - schemas/params/base.py
        - schemas/params/baselines.py
        - schemas/params/train.py
        - schemas/params/transformer.py
        - schemas/prep_reports.py
        - schemas/runs.py
        - ${paths.normalised}
        - ${paths.augmented}
      params:
        - train
        - models.${key}
        - scene.up_axis
      outs:
        - ${paths.models}/${key}
        - ${paths.models}/checkpoints/${key}:
            persist: true
      metrics:
        - ${paths.dvclive}/${key}/metrics.json:
            cache: false
      plots:
        # one curve per file: train_loss, val_ade_mm, val_ndq, lr (fit_s for one-shot models)
        - ${paths.dvclive}/${key}/plots/metrics:
            x: step
            cache: false
  evaluate:
    # every model of params `models` predicts every test scene (the normalised test split is
    # the request); scored against the DTW-aligned world-unit trajectories
    cmd: python -m stages.evaluate
    deps:
      - stages/__init__.py
      - stages/evaluate.py
      - tptraj/metrics.py
      - tptraj/plots.py
      - tptraj/models
      - tptraj/prep/normalise.py
      - tptraj/data.py
      - tptraj/geometry.py
      - tptraj/io.py
      - schemas/__init__.py
      - schemas/contract.py
      - schemas/demos.py
      - schemas/eval.py
      - schemas/params/base.py
      - schemas/params/baselines.py
      - schemas/params/evaluate.py
      - schemas/params/transformer.py
      - schemas/prep_reports.py
      - schemas/runs.py
      - ${paths.models}
      - ${paths.normalised}
      - ${paths.aligned}
    params:
      - evaluate
      - models
    outs:
      - ${paths.eval}/predictions.parquet
      - ${paths.eval}/plots:
          cache: false
    metrics:
      - ${paths.eval}/metrics.json:
          cache: false
    plots:
      - ${paths.eval}/ade.csv:
          cache: false
          template: bar_horizontal
          x: ade_mm
          y: label

# `dvc plots show/diff`: the per-model ADE bars come from evaluate's ade.csv (stage plots);
# the PNG figures (predictions vs truth, gripper-object correlation, ADE bars) as images
plots:
  - ${paths.eval}/plots/
