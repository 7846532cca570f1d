# The default DAG on the embedded synthetic lab: `dvc repro` from the project root.
# Each stage depends on its command's code through one fingerprint JSON, the md5 of every
# first-party file the command runs (written by the first stage, `fingerprint`; see
# `fingerprints/<command>.json` after a run), rather than a hand-kept list of files: an edit
# reruns exactly the stages whose code it touches, and `train@<model>` depends on its own
# model's module only, so editing one baseline does not retrain the transformer.
vars:
  - fingerprints: fingerprints
stages:
  fingerprint:
    cmd: >-
      python -m stages.fingerprint ${fingerprints} stages.simulate stages.triangulate
      stages.fit_poses stages.filter stages.align stages.normalise stages.augment stages.train
      stages.evaluate
    deps:
      - tptraj
      - schemas
      - stages
    params:
      # its keys: an entry that configures a model under another name (`class:`) gets its own
      # train JSON, of that model's code
      - models
    outs:
      # cached like any output, so that `dvc pull` restores it and a pulled clone is up to date
      - ${fingerprints}
  simulate:
    cmd: python -m stages.simulate
    deps:
      - ${fingerprints}/stages.simulate.json
    params:
      - simulate
      - scene.up_axis
    outs:
      # the synthetic lab, written to sim_raw: triangulate and fit_poses read paths.raw, this
      # folder by default, another (your recordings, which simulate never touches) if set
      - ${paths.sim_raw}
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
      - ${fingerprints}/stages.triangulate.json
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
      - ${fingerprints}/stages.fit_poses.json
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
      - ${fingerprints}/stages.filter.json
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
      - ${fingerprints}/stages.align.json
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
      - ${fingerprints}/stages.normalise.json
      - ${paths.aligned}
    params:
      - normalise
    outs:
      - ${paths.normalised}
  augment:
    cmd: python -m stages.augment
    deps:
      - ${fingerprints}/stages.augment.json
      - ${paths.normalised}
    params:
      - augment
      - scene.up_axis
    outs:
      - ${paths.augmented}
  train:
    # train@<model> for every entry of params `models`; a model refits when its own entry,
    # `train`, its own code (stages.train-<model>.json) or the data change. Every model
    # writes all three outputs: the fitted model, its checkpoint dir (persist: an interrupted
    # run resumes; run.json for all) and its DVCLive dir (per-epoch curves of iterative
    # models, the fit time of one-shot ones).
    foreach: ${models}
    do:
      cmd: python -m stages.train ${key}
      deps:
        - ${fingerprints}/stages.train-${key}.json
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
      - ${fingerprints}/stages.evaluate.json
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
