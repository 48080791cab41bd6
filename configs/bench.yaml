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
# tracker's jitter without lagging the object. Measured on test B, 2 sequences, with the earlier
# trace-less models and the authors' fitting weights: MPJPE 21.3 -> 18.2 mm, C-IoU 2.07 -> 7.73 %,
# accel 36.8 -> 9.86 mm/frame^2 against off.
smoothing:
  enabled: true
  # Cut-off at rest, Hz (lower: smoother, more lag).
  min_cutoff_hz: 1.0
  # Speed coefficient (s/m for translation, s/rad for rotation): higher lags less when moving.
  beta: 1.0
  # Cut-off of the speed estimate, Hz.
  derivative_cutoff_hz: 1.0

field:
  max_distance_m: 0.10

fitter:
  contact_threshold: 0.5
  # correspondence_weight, prior_pose_weight and acceleration_weight were chosen on the val
  # split (configs/eval.yaml, 2 sequences per set) by a grid: correspondence {2, 5, 20} x prior
  # pose {0.1, 0.3, 1} x acceleration {0, 1}; these values met the most of issue 4's targets (31 of
  # 33 without the offline method). The acceleration term against the two previous outputs made
  # every set worse online (T0.01 MPJPE 9.72 -> 11.5 mm, the other two as chosen): it
  # extrapolates the last outputs' errors. Then, with the pooled-noise model, prior_pose_weight x
  # penetration_weight: (0.3, 100) with 25 full iterations, the values before, met 30 of 33;
  # with 60, (0.1, 1000) met 31, (0.05, 1000) 31 and (0.03, 1000) 30. (0.05, 1000) leaves the
  # intersection volume near zero on every set (val/R-high 0.165 -> 0.003 cm^3; (0.1, 1000)
  # 0.158). These are the library's defaults (the authors': 20, 0.01, 1.0, no penetration term).
  correspondence_weight: 2.0
  # Correspondence j weighs 1 / (1 + |d_j| / correspondence_falloff_m) times the weight above, so
  # that the points near contact count most, metres (0: all alike, the authors'). Chosen on val:
  # {0, 1, 2, 3, 5, 10, 20} mm; 2 mm lowered the MPJPE of every set against 0 (val/B 10.4 ->
  # 9.8 mm) and raised C-IoU on all but R-high (B 18.9 -> 20.5 %, R-high 21.5 -> 20.0 %).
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
  # 1e-6 let the stiff penetration term use up a 10 ms budget on 51 of 297 `toch bench` frames;
  # 1e-3 on 6, at the same val quality (filter/include/toch/filter/fitter.h).
  function_tolerance: 1.0e-3
  parameter_tolerance: 1.0e-8
  # At 10 ms, 12 of 297 frames ran out; at 15 ms, 1; with the 10 mm penetration margin, 2-5 at
  # 15 ms and none at 20 ms (filter/include/toch/filter/fitter.h).
  time_budget_ms: 20.0
  max_deviation_m: 0.05

