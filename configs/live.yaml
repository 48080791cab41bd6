# `toch refine --config configs/live.yaml`: the live service. Every key is optional; the value
# shown is the default used when it is absent. Units: metres, milliseconds where named `_ms`.

input:
  # Where the tracker publishes `frame` (and optionally `object`) messages (docs/PROTOCOL.md).
  endpoint: tcp://127.0.0.1:5555
  # false: connect to the tracker's PUB socket; true: bind, and let trackers connect.
  bind: false
output:
  # Where `refined` and `stats` messages are published.
  endpoint: tcp://127.0.0.1:5556
  bind: true
# Seconds between two `stats` messages.
stats_interval_s: 1.0

model:
  # The streaming (causal) denoiser, used when refiner.lookahead is 0.
  streaming: models/streaming/weights.pt
  # The offline (bidirectional) denoiser, used when refiner.lookahead > 0.
  offline: models/offline/weights.pt

refiner:
  # Frames kept in the causal window.
  window: 30
  # Frames passed through after a reset while the denoiser's state fills.
  warmup_frames: 2
  # Frames of lookahead L (latency L frames); 0 is strictly causal.
  lookahead: 0
  # A gap longer than this between two frames of a stream resets its window.
  max_gap_ms: 200
  # A point with a denoised correspondence probability at least this, and |d| <= 2 mm, is in
  # contact in the published contact state.
  contact_threshold: 0.5
  # Object surface samples the field is computed at, drawn once per object with sample_seed.
  num_points: 2000
  sample_seed: 0
  # LibTorch intra-op threads for the denoiser (1: the network step is small).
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
  # Correspondences farther than this are dropped (TOCH's 0.10 m).
  max_distance_m: 0.10

fitter:
  # Object points whose denoised correspondence probability is at least this are fitted.
  contact_threshold: 0.5
  # Weights of the fitting energy (filter/include/toch/filter/fitter.h): correspondence (per m²
  # and point), the prior toward the tracker's pose (per rad²) and translation (per m²), pose
  # smoothness, joint acceleration, shape and finger-pose regularisation, penetration.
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
  # At most this many correspondences are fitted; more are thinned by an even stride, their
  # weight scaled up to keep the energy's balance.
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
  # Vertices within this distance of the object at the warm start are penetration candidates;
  # a vertex that moves deeper than this during one solve escapes the term (fitter.h).
  penetration_margin_m: 0.01
  # Whether the shape (betas) is fitted.
  optimize_shape: true
  # Levenberg-Marquardt iteration caps of the rigid and the full stage.
  rigid_max_iterations: 10
  full_max_iterations: 60
  # Whether a warm-started frame runs the rigid stage too (the paper's two stages); off, a warm
  # frame goes straight to the full stage.
  rigid_stage_when_warm: false
  # Ceres' convergence tolerances: relative cost decrease and relative step size.
  # 1e-6 let the stiff penetration term use up a 10 ms budget on 51 of 297 `toch bench` frames;
  # 1e-3 on 6, at the same val quality (filter/include/toch/filter/fitter.h).
  function_tolerance: 1.0e-3
  parameter_tolerance: 1.0e-8
  # Wall-clock budget of one frame's fit; past it the tracker's frame goes out as `degraded`. At
  # 10 ms, 12 of 297 `toch bench` frames ran out (a hand sunk into the object takes 10-20 solver
  # iterations); at 15 ms, 1. With the 10 mm penetration margin, on a slow spell of the host,
  # 15 ms ran out on 2-5 frames and 20 ms on none (filter/include/toch/filter/fitter.h).
  time_budget_ms: 20.0
  # A fit farther than this from the tracker (MPJPE, metres) is `degraded`.
  max_deviation_m: 0.05

# Objects registered at start-up, id: mesh path (OBJ/PLY, closed, in the object's frame).
# Trackers can also register meshes in-band on the `object` topic.
objects: {}
