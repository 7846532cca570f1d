# Assembly benchmark (issue 7): `dvc repro benchmarks/assembly/dvc.yaml` from the project root.
# Per seed of the manifest: params -> import_poses -> filter -> align -> normalise -> augment ->
# train@<model> -> evaluate -> score; then results (results.json + RESULTS.md) over all seeds.
# Per-seed stages run in runs/<seed>/ (wdir) with the generated runs/<seed>/params.yaml, so
# the shared stage scripts read their usual `params.yaml` and relative `paths` unchanged.
stages:
  params:
    foreach: ${benchmark.seeds}
    do:
      cmd: python seed_params.py ${item}
      deps:
        - seed_params.py
        - ../../tptraj/benchmark.py
        - ../../tptraj/geometry.py
        - ../../tptraj/io.py
        - ../../schemas/__init__.py
        - ../../schemas/contract.py
        - ../../schemas/demos.py
        - ../../schemas/params/base.py
        - ../../schemas/params/benchmark.py
        - ../../schemas/params/evaluate.py
        - ../../schemas/params/importer.py
        - ../../schemas/params/perception.py
        - ../../schemas/params/prep.py
        - ../../schemas/params/sections.py
        - ../../schemas/params/simulate.py
        - ../../schemas/params/train.py
        - ../../schemas/params/transformer.py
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
        - ../../../../${import_poses.source}
        - ../../../../stages/__init__.py
        - ../../../../stages/import_poses.py
        - ../../../../tptraj/importers.py
        - ../../../../tptraj/data.py
        - ../../../../tptraj/prep/normalise.py
        - ../../../../tptraj/geometry.py
        - ../../../../tptraj/io.py
        - ../../../../schemas/__init__.py
        - ../../../../schemas/contract.py
        - ../../../../schemas/demos.py
        - ../../../../schemas/params/base.py
        - ../../../../schemas/params/importer.py
        - ../../../../schemas/prep_reports.py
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
        - ${paths.demos}
        - ../../../../stages/__init__.py
        - ../../../../stages/filter.py
        - ../../../../tptraj/prep/outliers.py
        - ../../../../tptraj/prep/normalise.py
        - ../../../../tptraj/data.py
        - ../../../../tptraj/io.py
        - ../../../../schemas/__init__.py
        - ../../../../schemas/contract.py
        - ../../../../schemas/demos.py
        - ../../../../schemas/params/base.py
        - ../../../../schemas/params/prep.py
        - ../../../../schemas/prep_reports.py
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
        - ${paths.filtered}
        - ../../../../stages/__init__.py
        - ../../../../stages/align.py
        - ../../../../tptraj/prep/align.py
        - ../../../../tptraj/prep/dtw.py
        - ../../../../tptraj/prep/normalise.py
        - ../../../../tptraj/geometry.py
        - ../../../../tptraj/data.py
        - ../../../../tptraj/io.py
        - ../../../../schemas/__init__.py
        - ../../../../schemas/contract.py
        - ../../../../schemas/demos.py
        - ../../../../schemas/params/base.py
        - ../../../../schemas/params/prep.py
        - ../../../../schemas/prep_reports.py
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
        - ${paths.aligned}
        - ../../../../stages/__init__.py
        - ../../../../stages/normalise.py
        - ../../../../tptraj/prep/normalise.py
        - ../../../../tptraj/data.py
        - ../../../../tptraj/io.py
        - ../../../../schemas/__init__.py
        - ../../../../schemas/contract.py
        - ../../../../schemas/demos.py
        - ../../../../schemas/params/base.py
        - ../../../../schemas/params/prep.py
        - ../../../../schemas/prep_reports.py
      params: [normalise, paths.aligned, paths.normalised]
      outs:
        - ${paths.normalised}

  augment:
    foreach: ${benchmark.seeds}
    do:
      wdir: ${benchmark.runs}/${item}
      cmd: python -m stages.augment
      deps:
        - ${paths.normalised}
        - ../../../../stages/__init__.py
        - ../../../../stages/augment.py
        - ../../../../tptraj/prep/augment.py
        - ../../../../tptraj/prep/normalise.py
        - ../../../../tptraj/geometry.py
        - ../../../../tptraj/data.py
        - ../../../../tptraj/io.py
        - ../../../../schemas/__init__.py
        - ../../../../schemas/contract.py
        - ../../../../schemas/demos.py
        - ../../../../schemas/params/base.py
        - ../../../../schemas/params/prep.py
        - ../../../../schemas/prep_reports.py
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
      - ${paths.normalised}
      - ${paths.augmented}
      - ../../../../stages/__init__.py
      - ../../../../stages/train.py
      - ../../../../tptraj/models
      - ../../../../tptraj/prep/normalise.py
      - ../../../../tptraj/data.py
      - ../../../../tptraj/geometry.py
      - ../../../../tptraj/io.py
      - ../../../../tptraj/metrics.py
      - ../../../../schemas/__init__.py
      - ../../../../schemas/contract.py
      - ../../../../schemas/demos.py
      - ../../../../schemas/params/base.py
      - ../../../../schemas/params/baselines.py
      - ../../../../schemas/params/train.py
      - ../../../../schemas/params/transformer.py
      - ../../../../schemas/prep_reports.py
      - ../../../../schemas/runs.py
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
        - ${paths.normalised}
        - ${paths.aligned}
        - ${paths.models}
        - ../../../../stages/__init__.py
        - ../../../../stages/evaluate.py
        - ../../../../tptraj/metrics.py
        - ../../../../tptraj/plots.py
        - ../../../../tptraj/models
        - ../../../../tptraj/prep/normalise.py
        - ../../../../tptraj/data.py
        - ../../../../tptraj/geometry.py
        - ../../../../tptraj/io.py
        - ../../../../schemas/__init__.py
        - ../../../../schemas/contract.py
        - ../../../../schemas/demos.py
        - ../../../../schemas/eval.py
        - ../../../../schemas/params/base.py
        - ../../../../schemas/params/baselines.py
        - ../../../../schemas/params/evaluate.py
        - ../../../../schemas/params/transformer.py
        - ../../../../schemas/prep_reports.py
        - ../../../../schemas/runs.py
      params: [evaluate, models, paths.normalised, paths.aligned, paths.models, paths.eval]
      outs:
        - ${paths.eval}

  score:
    foreach: ${benchmark.seeds}
    do:
      wdir: ${benchmark.runs}/${item}
      cmd: python ../../score.py
      deps:
        - ${paths.demos}
        - ${paths.models}
        - ../../score.py
        - ../../../../tptraj/benchmark.py
        - ../../../../tptraj/models
        - ../../../../tptraj/prep/normalise.py
        - ../../../../tptraj/data.py
        - ../../../../tptraj/geometry.py
        - ../../../../tptraj/io.py
        - ../../../../tptraj/metrics.py
        - ../../../../schemas/__init__.py
        - ../../../../schemas/contract.py
        - ../../../../schemas/demos.py
        - ../../../../schemas/params/base.py
        - ../../../../schemas/params/baselines.py
        - ../../../../schemas/params/benchmark.py
        - ../../../../schemas/params/importer.py
        - ../../../../schemas/params/transformer.py
        - ../../../../schemas/prep_reports.py
        - ../../../../schemas/runs.py
      params: [benchmark.models, import_poses.assembly, paths.demos, paths.models,
               paths.reports]
      outs:
        - ${paths.reports}/assembly_scores.json:
            cache: false

  results:
    cmd: python make_results.py
    deps:
      - ${benchmark.runs}
      - make_results.py
      - ../../tptraj/benchmark.py
      - ../../tptraj/importers.py
      - ../../tptraj/geometry.py
      - ../../tptraj/io.py
      - ../../schemas/__init__.py
      - ../../schemas/contract.py
      - ../../schemas/demos.py
      - ../../schemas/params/base.py
      - ../../schemas/params/benchmark.py
      - ../../schemas/params/importer.py
      - ../../schemas/params/transformer.py
      - ../../schemas/runs.py
      - ../../${import_poses.source}/published_results.json
      - ../../${import_poses.source}/splits.json
    params: [benchmark, import_poses.source, paths.reports, models]
    metrics:
      - ${benchmark.results_json}:
          cache: false
    outs:
      - ${benchmark.results_md}:
          cache: false
