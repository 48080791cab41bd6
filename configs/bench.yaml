# `toch bench --config configs/bench.yaml`: the refiner's end-to-end latency per stage, on
# synthetic grasps of the test families with the balanced noise B. The keys are those of
# configs/live.yaml's refiner sections (model, refiner, field, fitter), documented there; every
# key is optional and takes the default of its options struct when absent.

model:
  streaming: models/streaming/weights.pt
  offline: models/offline/weights.pt

refiner:
  window: 30
  warmup_frames: 2
  lookahead: 0
  max_gap_ms: 200
  contact_threshold: 0.5
  num_points: 2000
  sample_seed: 0
  torch_threads: 1

# Beyond the paper: a One Euro filter on the tracked hand in the object's frame, before the
# field (filter/include/toch/filter/refiner.h). A held hand stands still there, so it removes the
# tracker's jitter without lagging the object. On by default: against off, it lowered the MPJPE
# and cut the acceleration error to about a quarter on test/B.
smoothing:
  enabled: true
  # Cut-off at rest, Hz (lower: smoother, more lag), at the reference noise of `adaptive`.
  min_cutoff_hz: 8.0
  # Speed coefficient (s/m for translation, s/rad for rotation): higher lags less when moving.
  beta: 0.1
  # Cut-off of the speed estimate, Hz.
  derivative_cutoff_hz: 1.0
  # Cut-off at rest of the finger joints, Hz (0: min_cutoff_hz), at the reference noise. A
  # tracker's fingers and wrist jitter differently.
  articulation_min_cutoff_hz: 4.0
  # The cut-offs adapt to each stream's own jitter, estimated over its last frames
  # (filter/include/toch/filter/one_euro.h): the cut-offs above hold at this reference noise
  # (standard deviation per frame and coordinate) and scale as (reference / estimate)^(2/3),
  # within the bounds, so that a clean tracker is not lagged and a noisy one is smoothed more.
  # Remove the block (or `enabled: false`) for fixed cut-offs. The cut-offs and beta above are
  # `toch eval`'s one_euro_adaptive choice on every set's val recordings (configs/eval.yaml, the
  # same reference noise); against the fixed 1 Hz and beta 1, on 6 test sequences a set, the
  # refiner's MPJPE fell on every set (R-low 11.6 -> 5.6 mm, B 13.4 -> 10.5 mm).
  adaptive:
    enabled: true
    trans_m: 0.005
    global_orient_rad: 0.02
    articulation_rad: 0.05
    lowest_cutoff_hz: 0.1
    highest_cutoff_hz: 16.0
    window_frames: 30
  # While the hand is in contact (the previous frame's denoised field had contact points), the
  # cut-offs at rest above are multiplied by this (0 < scale <= 1; 1: off): a held hand stands
  # still in the object's frame, so there the tracker's motion is mostly noise. Chosen on val
  # (configs/eval.yaml).
  contact_cutoff_scale: 0.5

field:
  max_distance_m: 0.10

fitter:
  contact_threshold: 0.3
  # These values are the library's defaults, chosen on the val split; the reason for each is in
  # configs/eval.yaml and filter/include/toch/filter/fitter.h.
  correspondence_weight: 2.0
  # Correspondence j weighs 1 / (1 + |d_j| / correspondence_falloff_m) times the weight above, so
  # that the points near contact count most, metres (0: all alike, the authors').
  correspondence_falloff_m: 0.002
  max_correspondences: 400
  prior_pose_weight: 0.05
  prior_trans_weight: 1.0
  smoothness_weight: 0.05
  acceleration_weight: 0.0
  shape_weight: 0.001
  # The pull toward the tracker's shape (betas), per unit^2: the shape stays the tracker's.
  prior_shape_weight: 1.0
  pose_norm_weight: 0.0001
  penetration_weight: 1000.0
  penetration_margin_m: 0.01
  optimize_shape: true
  rigid_max_iterations: 10
  full_max_iterations: 60
  rigid_stage_when_warm: false
  function_tolerance: 1.0e-3
  parameter_tolerance: 1.0e-8
  time_budget_ms: 20.0
  max_deviation_m: 0.05
  # The gate against the tracked hand, metres (configs/live.yaml).
  correspondence_gate_m: 0.025


# The hand models (--hand and --hand-left override these): configs/live.yaml documents the keys.
hand:
  model: ""
  left_model: ""
