# `toch eval --config configs/eval.yaml`: the quality benchmark (docs/EVAL.md). Every key is
# optional; the value shown is the default used when it is absent. Units: metres, except where a
# key names `_mm` or `_hz`.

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
# tracker's jitter without lagging the object. On by default: against off, it lowered the MPJPE
# and cut the acceleration error to about a quarter on test/B.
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
  # each set's shared one_euro choice too. 0.5, chosen on the val split: against 1 it raised
  # `stream`'s C-IoU on every set (the contact had flickered within a grasp), at up to 0.65 mm
  # more MPJPE.
  contact_cutoff_scale: 0.5

field:
  max_distance_m: 0.10
fitter:
  # Below the authors' 0.5: the points that the streaming model gives 0.3-0.5 carry evidence too,
  # and correspondence_falloff_m keeps those with a large d light. Chosen on the val split over
  # 0.1-0.5: lower MPJPE and higher C-IoU than 0.5 on every set; below 0.3, B's C-IoU falls. (The
  # refiner's own contact_threshold, for the published contact state and the contact smoothing,
  # stays 0.5: at 0.3 it was worse.)
  contact_threshold: 0.3
  # correspondence_weight, prior_pose_weight, acceleration_weight and penetration_weight were
  # chosen together on the val split (the authors': 20, 0.01, 1.0, no penetration term). Against a
  # denoised field still millimetres off, the authors' balance let the correspondences bend good
  # fingers away. Online, the acceleration term pulls toward the extrapolation of the two previous
  # outputs and carries their errors forward: every set was worse with it, so it is off. A
  # penetration weight of 1000 against a pose prior of 0.05 leaves the intersection volume near
  # zero on every set. These are the library's defaults.
  correspondence_weight: 2.0
  # Correspondence j weighs 1 / (1 + |d_j| / correspondence_falloff_m) times the weight above, so
  # that the points near contact count most, metres (0: all alike, the authors'). Chosen on the
  # val split over 0-20 mm: against 0, 2 mm lowered the MPJPE of every set.
  correspondence_falloff_m: 0.002
  # At most this many correspondences are fitted (the cap seldom binds: 600 gave the same
  # quality).
  max_correspondences: 400
  prior_pose_weight: 0.05
  prior_trans_weight: 1.0
  # The authors' 0.05; 0.02 was worse on the val split.
  smoothness_weight: 0.05
  acceleration_weight: 0.0
  shape_weight: 0.001
  # The pull toward the tracker's shape (betas), per unit^2: the shape stays the tracker's.
  prior_shape_weight: 1.0
  pose_norm_weight: 0.0001
  penetration_weight: 1000.0
  # Penetration candidates: hand vertices within this distance of the object at the warm start.
  # At 5 mm, fingers that the prior pulled deeper during one solve escaped the term; 10 mm lowered
  # the IV and the MPJPE of R-high and tracker on the val split, and 20 mm was worse again.
  penetration_margin_m: 0.01
  optimize_shape: true
  rigid_max_iterations: 10
  full_max_iterations: 60
  rigid_stage_when_warm: false
  # At 1e-6 the stiff penetration term used up the time budget on a sixth of `toch bench`'s
  # frames; 1e-3 gives the same val quality (filter/include/toch/filter/fitter.h).
  function_tolerance: 1.0e-3
  parameter_tolerance: 1.0e-8
  # The eval measures quality, not latency (that is `toch bench`): a budget that does not bind,
  # so that the iteration caps above bound each fit and the scores do not depend on the host's
  # load (a fit cut short changes the frames after it, and a binding budget made two runs
  # differ).
  time_budget_ms: 1000.0
  max_deviation_m: 0.05
  # A correspondence whose target lies farther than this from its hand point on the tracker's
  # (smoothed) hand is dropped (0: none). As a grasp is released, the denoiser's memory holds the
  # contact for a few frames while the hand leaves; ungated, the fit followed it back to the
  # object until max_deviation_m sent the raw tracker's frames out. 2.5 cm, chosen on the val
  # split over 2-4 cm: lower MPJPE than ungated on every set at the same C-IoU; 2 cm cut the good
  # targets of T0.02's 2 cm noise. It must exceed the tracker's error after smoothing.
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
  # fingers on an exact wrist, the T sets the reverse. On the val split the tuning picks slow
  # fingers under a fast wrist for the R sets and the reverse for the T sets; shared with
  # `stream`, this raised the C-IoU of R-low and R-high.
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

# The quality targets checked on the measurement, one inequality each (the file documents its
# keys; docs/EVAL.md, "Targets"). `--targets` replaces it for one run.
targets: configs/eval_targets.yaml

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
