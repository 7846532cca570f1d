# Assembly benchmark (issue 7): run with `dvc repro benchmarks/assembly/dvc.yaml` from the
# project root. Every section except `benchmark` is an ordinary stage section; seed_params.py
# copies them into runs/<seed>/params.yaml (seed + manifest filled into import_poses.assembly),
# and each per-seed stage runs in runs/<seed>/ (DVC wdir), so `paths` is relative to that folder.
benchmark:
  manifest: n15_v3t3
  seeds: [9871, 9872, 9873, 9874, 9875]
  # must list exactly the entries of section `models` (evaluate scores every entry)
  models: [mean, ridge, ridge_select, frame_mean, tpgmm, kmp, tppromp, tp_transformer_ensemble]
  runs: runs
  results_json: results.json
  results_md: RESULTS.md

paths:
  raw: data/raw
  truth: data/truth
  markers: data/markers.parquet
  demos: data/demos
  filtered: data/filtered
  aligned: data/aligned
  normalised: data/normalised
  augmented: data/augmented
  models: models
  dvclive: dvclive
  eval: eval
  reports: reports

# robot base frame: z points up (objects on the table at z ≈ 20 mm, home pose at z ≈ 293 mm)
scene:
  up_axis: z

import_poses:
  format: assembly
  # relative to the project root (not to this folder)
  source: ../shared/data/assembly
  name: assembly
  rate_hz: 12.5
  length_unit: mm
  gripper_orientation: true
  object_orientation: true
  task: null
  assembly:
    manifest: n15_v3t3  # overwritten per run by benchmark.manifest
    seed: 9871          # overwritten per run by each of benchmark.seeds
    drop_objects: [action_1/bin1]
    position_only_types: []
    pad_to_upstream_length: true

# The manifest fixes the demos and their split (upstream already removed its bad demos):
# min_demos above any task's demo count switches the start/end outlier passes off, so no
# manifest demo is dropped; the split weights are unused because every split is assigned.
filter:
  criterion: per_axis
  n_sigma: 3.0
  min_demos: 1000
  min_sigma_mm: 1.0
  min_steps: 10
  split: {train: 15, val: 3, test: 3}
  seed: 0

# The data is phase-aligned with equal lengths per task (after padding) and repeated time
# stamps: DTW is not a no-op on it (and its speed cost is undefined at dt = 0), so it is off.
align:
  method: none
  on_ratio: drop
  reference_from: train

normalise:
  fit_on: trajectories

# ±45° about the vertical through a random trajectory point, chosen on validation
# (val_sweep.py, seeds 9871-9873: ±45° 13.9 mm, ±30° 14.3 mm, 0-360° 17.0 mm; seed 9871 alone:
# ±10° 18.3, ±15° 17.1, ±30° 15.1, ±45° 14.6, ±60° 15.4; pivot at the start: worse; no
# augmentation: 22.7 mm). The layout is anisotropic: a fixed jig and home pose.
augment:
  method: rotation
  copies: 10
  angle_min_deg: -45.0
  angle_max_deg: 45.0
  pivot: random_step
  gripper_orientation: rotate
  seed: 0

train:
  seed: 0
  threads: 2
  progress: false

evaluate:
  n_plot_demos: 3
  seed: 0
  dpi: 90

models:
  # 10 static rotation copies per demo: one epoch = 495 demos; ~2 min per seed on 2 cores.
  # Chosen on the validation demos (val_sweep.py, seeds 9871-9873): output: offset_from_mean
  # (14.3 mm against 16.3 for output: pose); d_model 128 / d_ff 512 (13.39 mm against 13.88 for
  # the default preset's 64 / 256, better on each seed; 32 / 128: 18.3 on seed 9871);
  # attention_dropout 0 (13.33 mm against 13.84 on an Intel Xeon, better on each seed; the
  # residual, feed-forward and input dropouts stay at 0.1); one encoder and one decoder layer
  # (13.08 mm against 13.32 for 2 + 2 over seeds 9871-9875, better on 4 of 5; ~2x faster).
  # The TP-Transformer is a deep ensemble of two such networks with decoder_stride 2, for about
  # one stride-1 network's training: 12.78 / 12.91 mm (two pairs of training seeds) over seeds
  # 9871-9875 against 13.08 for the single stride-1 network (13.25 its mean over 3 training
  # seeds); 3 and 4 stride-2 members 12.65 / 12.67 (EXPERIMENTS.md, footnotes 30-31).
  # Each prediction is moved onto the affine hull of its sub-task's recorded train demos
  # (tptraj/models/hull.py), keeping a quarter of its positions' part outside the hull and none
  # of its quaternions': 12.37 mm / NDQ 0.033 against 12.78 / 0.044 over seeds 9871-9875,
  # better on each (footnote 40); the test scenes share the recorded demos' frame (fixed jig).
  # The pose is projected at once onto the joint hull of [positions, 2·quaternions], and each
  # member's epoch is chosen on its projected validation prediction: 12.07 mm / NDQ 0.032,
  # better on each seed (footnote 41). The object quaternions enter signed toward their (task,
  # type)'s mean rotation (`object_rotation: quaternion_aligned`; the recorded signs are
  # arbitrary, and the bolt is often turned ~180°, where qw ≥ 0 jumps): 12.02 mm / NDQ 0.026
  # against 12.19 / 0.032 on an AMD EPYC, NDQ better on each seed (footnote 43). The second
  # member does not see the bolt's and nut's orientations, so the two err in different places
  # (the gripper's quaternion comes from the first alone): 11.74 / 11.96 / 11.95 / 12.26 mm for
  # four such pairs against 12.02 / 12.32 for two chosen pairs, the same training (footnote 47).
  # Each network keeps the mean of its 5 best epochs' weights: in a nested check (the epochs
  # chosen on 6 validation demos, scored on the other 3) 12.15 mm against 12.32 for the best
  # epoch alone (3 epochs: 12.18), at no training cost (footnote 49). A third member (seeing
  # every orientation) trains beside the other two, one thread each, in the time the pair took
  # one after the other: in expectation a triple gains 0.07-0.08 mm on a pair (footnotes 48, 50).
  # The third trains on targets whose positions are half-way to a cross-fitted ridge_select's
  # path (`distill`, tptraj/models/distill.py), so it errs more like the ridge and less like the
  # other two: 11.96 mm against 12.09 for a plain third member on an AMD EPYC with AVX-512,
  # better on 4 seeds of 5; held out in a nested check 12.14 against 12.30 (footnotes 52, 53).
  # A fourth member trains on targets a quarter of the way to that path, four at once: 11.94 mm
  # against the triple's 11.96 (a fourth hiding the bolt's and nut's orientations 11.94; a
  # fifth 11.97-11.98) for ~1.4x the triple's training; in expectation more members cannot do
  # worse (footnote 54). The demo weights of the projection change along the trajectory, over
  # three overlapping triangular time windows (`windows: 3`, tptraj/models/hull.py): on the
  # committed four's validation predictions 11.835 mm against 11.935, better on each seed
  # (windows 2 / 4 / 5 / 6: 11.935 / 11.907 / 11.871 / 11.900; footnote 57). After training,
  # the ensemble chooses the hull's position residual on its validation demos
  # (`choose_position_residual`; 1 keeps the positions as predicted): at K = 15 it chooses the
  # quarter on every seed, while the fewer demos of K = 1 / 2 / 5 call for more of the
  # prediction outside their hull (footnote 58)
  tp_transformer_ensemble:
    members: 4
    choose_position_residual: [0.0, 0.25, 0.5, 0.75, 1.0]
    member_overrides: [{}, {hidden_orientation_types: [bolt, nut]}, {distill: {weight: 0.5}},
                       {distill: {weight: 0.25}}]
    parallel_members: 4
    model: {preset: default, max_epochs: 40, batch_size: 32, warmup_epochs: 2, patience: 40,
            output: offset_from_mean, d_model: 128, d_ff: 512, attention_dropout: 0.0,
            n_encoder_layers: 1, n_decoder_layers: 1, decoder_stride: 2, average_best_epochs: 5,
            object_rotation: quaternion_aligned,
            hull_projection: {position_residual: 0.25, orientation_residual: 0.0,
                              quaternion_weight: 2.0, select_epoch: true, windows: 3}}
  tpgmm: {up_axis: z}
  kmp: {up_axis: z}
  tppromp: {up_axis: z}
  mean: {}
  ridge: {}
  # the objects too are chosen on the validation demos (greedy forward selection, with λ)
  ridge_select: {}
  frame_mean: {up_axis: z}
