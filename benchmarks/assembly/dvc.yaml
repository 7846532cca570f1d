# Assembly benchmark (issue 7): `dvc repro benchmarks/assembly/dvc.yaml` from the project root.
# Per seed of the manifest: params -> import_poses -> filter -> align -> normalise -> augment ->
# train@<model> -> evaluate -> score; then results (results.json + RESULTS.md) over all seeds.
# Per-seed stages run in runs/<seed>/ (wdir) with the generated runs/<seed>/params.yaml, so
# the shared stage scripts read their usual `params.yaml` and relative `paths` unchanged.
# Each stage depends on its command's code through one fingerprint JSON (the md5 of every
# first-party file the command runs, written by `fingerprint`) rather than a list of files:
# DVC rewrites the whole dvc.lock after each of its 82 stages, and the lists made it 265 kB.
vars:
  - fingerprints: fingerprints
stages:
  fingerprint:
    cmd: >-
      python -m stages.fingerprint ${fingerprints} seed_params.py stages.import_poses
      stages.filter stages.align stages.normalise stages.augment stages.train stages.evaluate
      score.py make_results.py
    deps:
      - ../../tptraj
      - ../../schemas
      - ../../stages
      - seed_params.py
      - score.py
      - make_results.py
    params:
      # its keys: an entry that configures a model under another name (`class:`) gets its own
      # train JSON, of that model's code
      - models
    outs:
      # cached like any output, so that `dvc pull` restores it and a pulled clone is up to date
      - ${fingerprints}

  params:
    foreach: ${benchmark.seeds}
    do:
      cmd: python seed_params.py ${item}
      deps:
        - ${fingerprints}/seed_params.py.json
      params: [benchmark, paths, scene, import_poses, filter, align, normalise, augment, train,
               evaluate, models]
      outs:
        - ${benchmark.runs}/${item}/params.yaml:
            cache: false

  import_poses:
    foreach: ${benchmark.seeds}
    do:
      wdir: ${benchmark.runs}/${item}
      cmd: python -m stages.import_poses
      deps:
        - ../../${fingerprints}/stages.import_poses.json
        - ../../../../${import_poses.source}
      params: [import_poses, paths.demos, paths.reports]
      outs:
        - ${paths.demos}
        - ${paths.reports}/import_poses.json

  filter:
    foreach: ${benchmark.seeds}
    do:
      wdir: ${benchmark.runs}/${item}
      cmd: python -m stages.filter
      deps:
        - ../../${fingerprints}/stages.filter.json
        - ${paths.demos}
      params: [filter, paths.demos, paths.filtered, paths.reports]
      outs:
        - ${paths.filtered}
        - ${paths.reports}/filter.json

  align:
    foreach: ${benchmark.seeds}
    do:
      wdir: ${benchmark.runs}/${item}
      cmd: python -m stages.align
      deps:
        - ../../${fingerprints}/stages.align.json
        - ${paths.filtered}
      params: [align, paths.filtered, paths.aligned, paths.reports]
      outs:
        - ${paths.aligned}
        - ${paths.reports}/align.json

  normalise:
    foreach: ${benchmark.seeds}
    do:
      wdir: ${benchmark.runs}/${item}
      cmd: python -m stages.normalise
      deps:
        - ../../${fingerprints}/stages.normalise.json
        - ${paths.aligned}
      params: [normalise, paths.aligned, paths.normalised]
      outs:
        - ${paths.normalised}

  augment:
    foreach: ${benchmark.seeds}
    do:
      wdir: ${benchmark.runs}/${item}
      cmd: python -m stages.augment
      deps:
        - ../../${fingerprints}/stages.augment.json
        - ${paths.normalised}
      params: [augment, scene, paths.normalised, paths.augmented]
      outs:
        - ${paths.augmented}

  train:
    matrix:
      seed: ${benchmark.seeds}
      model: ${benchmark.models}
    wdir: ${benchmark.runs}/${item.seed}
    cmd: python -m stages.train ${item.model}
    deps:
      - ../../${fingerprints}/stages.train-${item.model}.json
      - ${paths.normalised}
      - ${paths.augmented}
    params:
      - train
      - models.${item.model}
      - scene.up_axis
      - paths.normalised
      - paths.augmented
      - paths.models
      - paths.dvclive
    outs:
      - ${paths.models}/${item.model}
      - ${paths.models}/checkpoints/${item.model}:
          persist: true
      - ${paths.dvclive}/${item.model}:
          cache: false

  evaluate:
    foreach: ${benchmark.seeds}
    do:
      wdir: ${benchmark.runs}/${item}
      cmd: python -m stages.evaluate
      deps:
        - ../../${fingerprints}/stages.evaluate.json
        - ${paths.normalised}
        - ${paths.aligned}
        - ${paths.models}
      params: [evaluate, models, paths.normalised, paths.aligned, paths.models, paths.eval]
      outs:
        - ${paths.eval}

  score:
    foreach: ${benchmark.seeds}
    do:
      wdir: ${benchmark.runs}/${item}
      cmd: python ../../score.py
      deps:
        - ../../${fingerprints}/score.py.json
        - ${paths.demos}
        - ${paths.models}
      params: [benchmark.models, import_poses.assembly, paths.demos, paths.models,
               paths.reports]
      outs:
        - ${paths.reports}/assembly_scores.json:
            cache: false

  results:
    cmd: python make_results.py
    deps:
      - ${fingerprints}/make_results.py.json
      - ${benchmark.runs}
      - ../../${import_poses.source}/published_results.json
      - ../../${import_poses.source}/splits.json
    params: [benchmark, import_poses.source, paths.reports, models]
    metrics:
      - ${benchmark.results_json}:
          cache: false
    outs:
      - ${benchmark.results_md}:
          cache: false
