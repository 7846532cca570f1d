# One section per stage (validated by schemas/params/*); dvc.yaml lists the exact keys used.
paths:
  # the recordings triangulate and fit_poses read: set it to your folder of recordings
  # (README: Bring your own recordings); simulate writes the synthetic lab's to sim_raw only
  raw: data/raw
  sim_raw: data/raw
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

scene:
  up_axis: y

# Hyperparameters per model; `train@<model>` (dvc.yaml foreach) refits only the model whose entry changed.
models:
  # schemas/params/transformer.py; `preset: thesis` = thesis §3.4.4. Epochs sized for 2 cores:
  # one epoch = 891 augmented demos, ~7 s on an AVX-512 CPU (the whole DAG in ~6 min) and up
  # to ~27 s on one without in a slow hour (README: make run takes 6-26 min)
  tp_transformer: {preset: default, max_epochs: 50, batch_size: 32, warmup_epochs: 2, patience: 50,
                   output: offset_from_mean}
  tpgmm: {}
  kmp: {}
  tppromp: {}
  mean: {}
  ridge: {}
  # ridge on the objects chosen on the validation split (greedy forward selection, with λ)
  ridge_select: {}
  frame_mean: {}

# Invalid-demo filter (thesis §3.3.1) + split assignment; schemas/params/prep.py FilterParams.
filter:
  criterion: euclidean
  n_sigma: 3.0
  leave_one_out: true
  min_demos: 5
  min_sigma_mm: 1.0
  min_steps: 10
  split: {train: 30, val: 5, test: 5}
  seed: 0

# DTW alignment (thesis §3.3.2): Sakoe-Chiba symmetric P=1 on gripper speed.
align:
  method: dtw
  on_ratio: drop
  reference_from: train
  speed: per_duration

# Isotropic z-score fitted on the train split (thesis §3.3.4).
normalise:
  fit_on: trajectories

# Rotation augmentation about scene.up_axis (thesis §3.3.3), train split only. The thesis turns
# by 0-359°; this lab's layout is not rotation-free (a fixed home pose, each object type in its
# own region), so the range is chosen on the validation split (2026-12-20, TP-Transformer, best
# val ADE mm / NDQ for training seeds 0 and 1): ±90° 31.9 / 34.4 mm (NDQ 0.165 / 0.166),
# ±45° 33.6 / 35.3 (0.180 / 0.118), 0-360° 41.3 / 38.2 (0.241 / 0.176); ±135° 33.7 (seed 0).
# start_blend: every copy leaves from its demo's recorded start (the gripper's turn ramps up
# over the first quarter of the steps), since this lab's demonstrator always starts at one home
# pose (2026-12-20, the same probe at ±90°): 0.25 30.3 / 31.7 mm (NDQ 0.173 / 0.151), 0.1
# 30.2 / 32.3 (0.186 / 0.176), 0.5 34.0 (seed 0), 0 (the rigid copy) 31.9 / 34.4.
augment:
  method: rotation
  copies: 10
  angle_min_deg: -90.0
  angle_max_deg: 90.0
  pivot: random_step  # or start: copies keep the demo's start position
  gripper_orientation: rotate  # or keep: the gripper's quaternions are not turned
  start_blend: 0.25
  seed: 0

# Pose-level import (not in the default DAG; `python -m stages.import_poses`): a dataset whose
# object poses are known -> data/demos. Format: benchmarks/assembly/README.md; schemas/params/importer.py.
import_poses:
  format: pose_level
  source: data/poses
  name: poses
  rate_hz: 12.5
  length_unit: mm
  gripper_orientation: true
  object_orientation: true
  task: null
  assembly:
    manifest: n15_v3t3
    seed: 9871
    drop_objects: [action_1/bin1]
    position_only_types: []
    pad_to_upstream_length: true

# train@<model> (stages/train.py; schemas/params/train.py). Model hyperparameters: `models`.
train:
  seed: 0
  threads: 2
  progress: true

# DLC 2D → 3D markers (formats.md §3 method A); schemas/params/perception.py TriangulateParams.
triangulate:
  pcutoff: 0.6
  # a view with both DLC's raw and _filtered CSV of one scorer: which to read
  dlc_output: filtered
  max_epipolar_px: 12.0
  max_reproj_px: 10.0
  min_depth_mm: 300.0
  max_depth_mm: 3000.0
  allow_truncate: false
  # temporal continuity: off the line between the previous and next points by more than this
  max_jump_mm: 60.0
  continuity_frames: 3

# Template fitting, initial object poses, gripper gaps; schemas/params/perception.py FitPosesParams.
fit_poses:
  rate_hz: 12.5
  # tracker rows -> camera frames: auto = by timestamp when the rows drift more than half a frame
  # from k / rate_hz (the lab's LabVIEW logs run at 8-20 Hz), else row k is frame k
  tracker_clock: auto
  clock_tolerance_frames: 0.5
  min_collinearity_ratio: 0.05
  loo_rms_drop: 0.5
  loo_min_rms_mm: 1.0
  max_fit_rms_mm: 30.0
  reach_mm: 150.0
  min_frames: 3
  outlier_mad: 3.0
  max_gap_frames: 12
  gap_position: cubic

evaluate:
  n_plot_demos: 3
  seed: 0
  dpi: 90

# The synthetic lab (tptraj/sim; schemas/params/simulate.py): 3 tasks x demos_per_task demos
# in the real file formats (data/raw) + ground truth (data/truth). Noise per formats.md §7.
simulate:
  seed: 20260113
  demos_per_task: 40
  tasks: [pick_place, pour, shoot]
  fps: 12.5
  duration_ratio: 1.6
  segment_jitter: 0.15
  duration_scale: 1.0
  tremor_mm: 0.5
  tremor_deg: 0.2
  start_jitter_mm: 35.0
  fault_fraction: 0.1
  fault_kinds: [glitch, wrong_start]
  fault_offset_sigmas: 10.0
  session_start_unix: 1737000000
  camera: {focal_px: 1400.0, image_width: 1920, image_height: 1080, baseline_mm: 120.0,
           height_mm: 950.0, tilt_deg: 8.0, k1: -0.04, k2: 0.01}
  dlc: {pixel_noise_px: 2.0, noise_rho: 0.6, occlusion_enter: 0.004, occlusion_enter_near: 0.03,
        occlusion_mean_run: 17.0, near_gripper_mm: 110.0, outlier_fraction: 0.03,
        placeholder_fraction: 0.1, nan_likelihood_one_fraction: 0.05, lowconf_fraction: 0.15}
  ndi: {position_noise_mm: 0.15, orientation_noise_deg: 0.04, missing_enter: 0.004,
        missing_mean_run: 4.0, sensor_hz: 60.0}
