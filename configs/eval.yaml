# `toch eval --config configs/eval.yaml`: the quality benchmark of issue 4 (docs/EVAL.md). Every
# key is optional; the value shown is the default used when it is absent. Units: metres, except
# where a key names `_mm` or `_hz`.

# --- The methods ------------------------------------------------------------------------------

model:
  # The streaming (causal) denoiser of method `stream`. Missing: `stream` is reported as missing.
  streaming: models/streaming/weights.pt
  # The offline (bidirectional) denoiser of method `offline` (RefineOffline, filter/offline.h).
  # Missing: `offline` is reported as missing.
  offline: models/offline/weights.pt

# The streaming refiner, as in configs/live.yaml (every key documented there).
refiner:
  window: 30
  warmup_frames: 2
  # Must be 0: `stream` is the strictly causal refiner.
  lookahead: 0
  max_gap_ms: 200
  contact_threshold: 0.5
  # Object surface samples of the refiner's (and the offline refinement's) fields, drawn once per
  # object with sample_seed.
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
  # Cut-off at rest of the finger joints, Hz (0: min_cutoff_hz). A tracker whose fingers are
  # noisier than its wrist wants them smoothed more: see configs/eval.yaml's one_euro block.
  articulation_min_cutoff_hz: 0.0
  # While the hand is in contact (the previous frame's denoised field had contact points), the
  # cut-offs at rest above are multiplied by this (0 < scale <= 1; 1: off): a held hand stands
  # still in the object's frame, so there the tracker's motion is mostly noise. It applies to
  # each set's shared one_euro choice too. Chosen on val, 15 sequences a set (stream MPJPE mm /
  # C-IoU %), 1 -> 0.5; C-IoU rose on every set, MPJPE by up to 0.65 mm:
  #   B 8.61 / 22.9 -> 9.25 / 24.0     T0.01 7.66 / 31.7 -> 7.71 / 32.2
  #   T0.02 12.7 / 13.3 -> 12.9 / 14.4  R-low 4.73 / 40.2 -> 5.13 / 42.2
  #   R-high 5.67 / 29.4 -> 6.00 / 30.9  tracker 12.8 / 10.8 -> 12.8 / 11.0
  # Tried with a trace-0.95 model and a fitter that reattached targets near contact (neither
  # landed): 0.25 was no better than 0.5 (B 11.0 / 24.5 against 9.15 / 24.8), and counting a frame
  # in contact only from 3 contact points lowered T0.02's C-IoU (22.3 -> 13.3 %).
  contact_cutoff_scale: 0.5

field:
  max_distance_m: 0.10
fitter:
  # Below the authors' 0.5: fitting the points the streaming model gives 0.3-0.5 as well helped
  # (correspondence_falloff_m keeps those with a large d light). Chosen on val (30 sequences a
  # set; stream MPJPE mm / C-IoU %):
  #   0.5   B 9.17 / 28.3  T0.01 7.62 / 35.4  T0.02 12.62 / 19.1  R-low 5.02 / 42.7
  #         R-high 5.86 / 32.9  tracker 12.68 / 10.7
  #   0.45  B 9.16 / 28.4  T0.01 7.62 / 35.4  T0.02 12.42 / 19.5  R-low 5.00 / 42.8
  #         R-high 5.84 / 33.1  tracker 12.71 / 10.7
  #   0.4   B 9.14 / 28.6  T0.01 7.61 / 34.9  T0.02 12.53 / 18.9  R-low 4.98 / 42.8
  #         R-high 5.84 / 33.3  tracker 12.65 / 10.8
  #   0.3   B 9.11 / 28.5  T0.01 7.54 / 35.8  T0.02 12.44 / 19.7  R-low 4.97 / 43.3
  #         R-high 5.81 / 33.9  tracker 12.61 / 11.3
  #   0.2   B 9.06 / 28.2  T0.01 7.47 / 36.1  T0.02 12.39 / 20.6  R-low 4.96 / 43.2
  #         R-high 5.80 / 34.1  tracker 12.56 / 11.2
  #   0.1   B 9.06 / 28.1  T0.01 7.45 / 36.5  T0.02 12.89 / 19.2  R-low 4.96 / 42.7
  #         R-high 5.81 / 33.7  tracker 12.43 / 11.6
  # 0.3 is better than 0.5 on every set in both; below it B's C-IoU (issue 4's tightest target)
  # falls. The refiner's own contact_threshold (the published contact state, and the contact
  # smoothing) at 0.3 too was worse (B 9.21 / 28.3, R-low 5.02 / 42.8). At 0.3,
  # correspondence_weight 3 was worse on every set's MPJPE (B 9.20 / 28.4, T0.02 12.50 / 19.2),
  # and max_correspondences 600 gave the same MPJPE and C-IoU as 400 (the cap seldom binds).
  contact_threshold: 0.3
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
  # With correspondence_gate_m, 0.02 looked better on 6 val sequences a set (MPJPE 0.1-0.2 mm
  # lower on every set) but was worse on 15 (T0.02 13.1 -> 13.4 mm, B C-IoU 19.2 -> 17.3 %).
  smoothness_weight: 0.05
  acceleration_weight: 0.0
  shape_weight: 0.001
  # The pull toward the tracker's shape (betas), per unit^2: the shape stays the tracker's.
  prior_shape_weight: 1.0
  pose_norm_weight: 0.0001
  penetration_weight: 1000.0
  # Penetration candidates: hand vertices within this distance of the object at the warm start.
  # With 5 mm, fingers that the prior pulled deeper during one solve escaped the term; 10 mm
  # took val/R-high (6 sequences) IV 0.217 -> 0.082 cm^3, C-IoU 19.4 -> 21.9 % and MPJPE 8.43 ->
  # 7.89 mm, and tracker IV 0.166 -> 0.064 cm^3 and MPJPE 13.6 -> 13.3 mm; the other sets moved
  # by at most 0.02 mm and 0.1 points. 20 mm: R-high 0.138 cm^3, 20.8 %, 8.07 mm.
  penetration_margin_m: 0.01
  optimize_shape: true
  rigid_max_iterations: 10
  full_max_iterations: 60
  rigid_stage_when_warm: false
  # 1e-6 let the stiff penetration term use up the 10 ms budget on 51 of 297 `toch bench` frames;
  # 1e-3 on 6, at the same val quality (filter/include/toch/filter/fitter.h).
  function_tolerance: 1.0e-3
  parameter_tolerance: 1.0e-8
  # The eval measures quality, not latency (that is `toch bench`): a budget that does not bind,
  # so that the iteration caps above bound each fit and the scores do not depend on the host's
  # load. At 50 ms, a few fits were cut on a loaded host, and each cut changed the frames after
  # it: two runs of val/T0.02 (15 sequences) gave C-IoU 13.3 % and 12.7 %, with 2 and 4 frames
  # degraded.
  time_budget_ms: 1000.0
  max_deviation_m: 0.05
  # A correspondence whose target lies farther than this from its hand point on the tracker's
  # (smoothed) hand is dropped (0: none). As a grasp is released, the denoiser's memory holds the
  # contact for a few frames while the hand leaves, and the fit followed it back to the object:
  # on val/T0.01 the fit's deviation from the tracker climbed 1 -> 3 -> 5.7 cm over the last
  # frames of a grasp, and the 12 frames past max_deviation_m went out as the raw tracker's.
  # Chosen on val (6 sequences a set; stream MPJPE mm / C-IoU %), against 0:
  #   0     B 10.7 / 21.1, T0.01 9.01 / 36.6, T0.02 14.0 / 11.0, R-low 6.27 / 44.2,
  #         R-high 7.31 / 31.3, tracker 13.6 / 11.9
  #   2 cm  B 8.88 / 21.3, T0.01 7.74 / 37.2, T0.02 13.7 / 7.88 (IV 1.4 cm^3: it cuts T0.02's
  #         good targets)
  #   2.5   B 9.18 / 21.0, T0.01 7.95 / 37.0, T0.02 12.7 / 11.1, R-low 4.96 / 44.4,
  #         R-high 6.00 / 31.4, tracker 12.6 / 12.1
  #   3     B 9.53 / 21.0, T0.01 8.17 / 36.7, T0.02 12.9 / 11.0, R-low 5.20 / 44.6,
  #         R-high 6.27 / 31.5, tracker 12.8 / 12.1
  #   3.5   B 9.75 / 21.1, T0.01 8.41 / 36.9, T0.02 13.0 / 11.3
  #   4     B 9.97 / 21.1, T0.01 8.71 / 36.4, T0.02 13.3 / 10.9
  correspondence_gate_m: 0.025

# The offline refinement (RefineOffline, filter/offline.h).
offline:
  # Its config: denoiser windows, sampling, field and the batch fit, every key documented there;
  # its `model.weights` is replaced by `model.offline` above. Missing: `offline` is reported as
  # missing.
  config: configs/offline.yaml

# The One Euro baseline (filter/one_euro.h), tuned on the `tune_split` split: every triple of the
# grid min_cutoff_hz x beta x articulation_min_cutoff_hz is run on the validation recordings and
# the triple with the lowest MPJPE (21 keypoints, mm, every frame) is used on the test split. beta
# is per unit of speed (s/m for translation, s/rad for rotation).
one_euro:
  min_cutoff_hz: [0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0]
  beta: [0.0, 0.1, 1.0, 10.0, 100.0]
  # The finger joints' own cut-off at rest, Hz (0: min_cutoff_hz), a third axis of the grid. One
  # cut-off for the whole hand is a compromise between noises that differ: the R sets jitter the
  # fingers on an exact wrist, the T sets the reverse. With this axis (6 val sequences a set),
  # one_euro chose the fingers' 1 Hz under a 16 Hz wrist on R-high, 2 under 16 on R-low and 16
  # under 1-2 on T; B kept one cut-off. Shared with `stream`, it took val/R-high C-IoU 21.9 ->
  # 29.2 %, MPJPE 7.89 -> 7.36 mm and IV 0.082 -> 0.001 cm^3, R-low C-IoU 32.6 -> 41.0 % (MPJPE
  # 6.14 -> 6.40 mm) and T0.02 MPJPE 14.2 -> 13.9 mm; T0.01, B and tracker moved by at most
  # 0.3 mm and 0.2 points, but tracker's IV rose 0.064 -> 0.212 cm^3 (raw 1.68).
  articulation_min_cutoff_hz: [0.0, 1.0, 2.0, 4.0, 8.0, 16.0]
  # Cut-off of the speed estimate, Hz (the filter's default).
  derivative_cutoff_hz: 1.0
  # true: a choice per noise set, on that set's validation recordings (the best a user who knows
  # the tracker's noise can do); false: one choice over every set's.
  per_set: true
  # true: `stream`'s smoothing in the object's frame (the `smoothing` block, when enabled) takes
  # each set's choice too, so that `stream` differs from `one_euro` only by what TOCH adds (the
  # field, the network and the fit; smoothing.contact_cutoff_scale still scales these cut-offs
  # while the network reports contact); false: it keeps the `smoothing` block's values.
  shared_with_stream: true
  # The split of `--data` to tune on; a set without recordings there keeps the filter's defaults
  # (1 Hz, beta 0), as does every set when only --recordings are given.
  tune_split: val
  # At most this many recordings per set, the first by name (0: all); --max-sequences caps it too.
  tune_max_sequences: 10

# --- The metrics (replay/include/toch/replay/evaluation.h) -----------------------------------

metrics:
  # The intersection volume costs tens of milliseconds per frame at 1 mm: it is computed on
  # frames 0, k, 2k, ... only (1: every frame). Every other metric is computed on every frame.
  iv_frame_stride: 5
  # Voxel pitch of the intersection volume, mm (GraspTTA's 10 mm is coarse for a hand).
  iv_voxel_mm: 1.0
  # An object sample is in contact when its correspondence on the hand is within this, mm (TOCH's
  # C-IoU: 2 mm).
  contact_distance_mm: 2.0
  # Area-uniform object samples the contact maps are compared on.
  contact_points: 2000

# Seed of the object samples of the contact maps (independent of refiner.sample_seed).
seed: 0
