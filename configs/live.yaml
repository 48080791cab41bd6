# `toch refine --config configs/live.yaml`: the live service. Every key is optional; the value
# shown is the default used when it is absent. Units: metres, milliseconds where named `_ms`.
# `toch eval` scores this file's refiner (configs/eval.yaml, `stream.config`): what is measured
# is what ships. The values below were chosen on the val split with `toch eval`; the reason for
# each is in filter/include/toch/filter/fitter.h and refiner.h.

input:
  # Where the tracker publishes `frame` (and optionally `object`) messages (docs/PROTOCOL.md).
  endpoint: tcp://127.0.0.1:5555
  # false: connect to the tracker's PUB socket; true: bind, and let trackers connect.
  bind: false
output:
  # Where `refined` and `stats` messages are published.
  endpoint: tcp://127.0.0.1:5556
  bind: true
# Seconds between two `stats` (and `ready`) messages.
stats_interval_s: 1.0
service:
  # Worker threads; each stream is pinned to one, so a slow stream delays only its worker's
  # streams. 0: one per core.
  workers: 0
  # Per-stream queue: latest (live: answer the newest frame, drop and count the older ones) or
  # all (replay, benchmarks: answer every frame in order).
  queue: latest
  # What each stream's frames go through: refiner (the field, the denoiser and the fit), or
  # one_euro (only the refiner's free-hand One Euro filter in the world frame, answered as
  # passthrough with reason one_euro: the baseline behind the same transport, `toch bench`).
  method: refiner
  # Frames waiting per stream under `all`; more are dropped and counted (stats.dropped).
  queue_capacity: 1024
  # Streams open at once; a frame of a further stream is answered with the tracker's own hand
  # (passthrough, reason stream_limit) and keeps no state.
  max_streams: 64
  # A stream without a frame for this long is closed and its memory freed, seconds.
  stream_idle_s: 10.0
  # Largest message accepted, MiB (a larger one is dropped by ZeroMQ).
  max_message_mib: 64
  # This process serves the streams of shard `index` of `count` (docs/DEPLOY.md).
  shard:
    index: 0
    count: 1
security:
  # CURVE encryption and authentication on both sockets (docs/PROTOCOL.md, "Sockets and
  # security"): the service is the CURVE server; trackers and consumers connect with its public
  # key. Off, every endpoint should stay on loopback.
  curve:
    enabled: false
    # The service's secret key file, from `toch keygen --out keys/service`.
    secret_key_file: ""
    # A directory of the public keys (*.key) of the trackers and consumers allowed in; empty:
    # any client that knows the service's public key.
    authorized_keys_dir: ""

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
  # While the hand is in contact (the previous frame's denoised field had contact points, and its
  # tracked hand was near the object: see `gate` below), the cut-offs at rest above are
  # multiplied by this (0 < scale <= 1; 1: off): a held hand stands
  # still in the object's frame, so there the tracker's motion is mostly noise. Chosen on val:
  # against 1 it raised the refiner's C-IoU on every set (the contact had flickered within a
  # grasp).
  contact_cutoff_scale: 0.5
  # A hand with no object (or an unknown one) is smoothed in the world frame, where a free hand
  # moves: by its own One Euro filter, with the keys above. It follows the hand closely: high
  # cut-offs and beta, adapting up to 64 Hz on a clean stream, so that a moving free hand is not
  # lagged and a clean tracker's hand is not changed. Chosen on the four real Leap Motion
  # recordings of tests/data/leap: against the unsmoothed hand, p99 0.13-0.77 mm and no lag
  # (the fixed 1 Hz with beta 300: p99 0.57-3.13 mm, one frame of lag on one).
  free_hand:
    min_cutoff_hz: 16.0
    beta: 1000.0
    derivative_cutoff_hz: 1.0
    articulation_min_cutoff_hz: 8.0
    adaptive:
      enabled: true
      highest_cutoff_hz: 64.0

# Beyond the paper: the fit follows a blend of the observed field (that of the smoothed tracked
# hand) and the denoised one, the denoiser's share w = s^2 / (s^2 + network_sigma_m^2) growing with
# the stream's own noise s (filter/include/toch/filter/field_fusion.h). A noisy tracker is corrected
# by the learned prior; a nearly clean one is left where it was. `enabled: false`: the denoised
# field alone, as in the paper.
fusion:
  enabled: true
  # The denoiser's error on a correspondence, metres: the stream noise at which w = 1/2. Chosen on
  # the val split (docs/EVAL.md): against the denoised field alone (finger lever 0.05), 4 mm
  # lowered the MPJPE on R-low (5.29 -> 4.39 mm), R-high (6.09 -> 5.60), T0.02 and B, and T0.02's
  # intersection volume tenfold; T0.01 and tracker stayed within 0.11 mm.
  network_sigma_m: 0.004
  # The stream's noise s is the jitter of its wrist translation, plus that of the wrist's and
  # the finger joints' rotations times these levers, m: how far each moves the hand's surface,
  # as far as the denoiser corrects it. The fingers' is 0, chosen on val over 0-0.05: the
  # denoiser corrects a noisy wrist but not noisy finger joints (its field on R-low and R-high,
  # whose noise is on the fingers alone, is worse than its input: models/streaming/model_card.md),
  # so finger jitter gives it no share. Against 0.05: R-low 4.39 -> 3.61 mm, R-high 5.60 ->
  # 4.61 mm, B 9.40 -> 9.41 mm, tracker 14.08 -> 14.17 mm.
  wrist_lever_m: 0.1
  finger_lever_m: 0.0

# The bound on the correction (filter/include/toch/filter/correction_bound.h): a refined hand may
# lie at most floor_m + noise_multiple * s from the tracked hand (MPJPE of the 21 keypoints, in
# the object's frame), s the stream's own noise as above but with these levers (both count: a
# noisy finger justifies a larger correction); a larger correction is scaled back toward the
# tracked hand, smoothly. The fitter's max_deviation_m below stays as the guard against a
# diverged fit. Chosen on the val split (`toch eval --split val --methods stream`, 10 sequences a
# set, docs/EVAL.md): with noise_multiple 3, a floor of 20 mm binds on at most one frame in 1114
# per set and moves no score by more than 0.004 mm; at 10 mm it bound 1-19 frames a set and
# tripled T0.02's IV (0.013 -> 0.044 cm³: a correction scaled back toward a tracked hand that
# sinks into the object takes some of the sinking with it), at 15 mm T0.02's IV rose by half.
bound:
  enabled: true
  floor_m: 0.020
  noise_multiple: 3.0
  wrist_lever_m: 0.1
  finger_lever_m: 0.05

# The fit's correspondence gate follows the stream's own noise
# (filter/include/toch/filter/correspondence_gate.h): a correspondence whose target lies farther
# than floor_m + noise_multiple * s from its hand point on the tracked (smoothed) hand is dropped,
# s the stream's noise as the bound takes it. After a release the denoiser's field holds the
# contact for a few frames; a tighter gate for a cleaner tracker lets the hand leave with it,
# and a noisier tracker keeps the targets that correct it. Until s is known (the first frames),
# and with `enabled: false`, fitter.correspondence_gate_m applies. Chosen on the val split
# (docs/EVAL.md, "Where the error lies: by phase"): against the fixed 2.5 cm, the refiner's MPJPE
# fell on every set with wrist noise (T0.01 7.90 -> 7.69 mm, B 9.85 -> 9.66 mm, tracker
# 14.27 -> 14.07 mm), its C-IoU within 0.2 points or higher.
# The same distance says whether the tracked hand is near the object: its own field has a
# correspondence within it. A hand away from the object gives the denoiser no share (the fit
# follows its own field) and is smoothed at the cut-offs out of contact, so that neither follows
# the denoiser's memory of a grasp the hand has left. On val this lowered the refiner's MPJPE on
# every set with wrist noise (T0.01 7.69 -> 7.39 mm, T0.02 12.57 -> 12.46 mm, B 9.66 -> 9.35 mm,
# tracker 14.07 -> 14.01 mm), the IV and C-IoU the same or better.
gate:
  enabled: true
  floor_m: 0.015
  noise_multiple: 0.5

field:
  # Correspondences farther than this are dropped (TOCH's 0.10 m).
  max_distance_m: 0.10

fitter:
  # Object points whose denoised correspondence probability is at least this are fitted (below
  # the authors' 0.5: chosen on val, fitter.h).
  contact_threshold: 0.3
  # Weights of the fitting energy (filter/include/toch/filter/fitter.h): correspondence (per m²
  # and point), the prior toward the tracker's pose (per rad²) and translation (per m²), pose
  # smoothness, joint acceleration, shape and finger-pose regularisation, penetration.
  # These values are the library's defaults, chosen on the val split; the reason for each is in
  # filter/include/toch/filter/fitter.h.
  correspondence_weight: 2.0
  # Correspondence j weighs 1 / (1 + |d_j| / correspondence_falloff_m) times the weight above, so
  # that the points near contact count most, metres (0: all alike, the authors').
  correspondence_falloff_m: 0.002
  # At most this many correspondences are fitted; more are thinned by an even stride, their
  # weight scaled up to keep the energy's balance.
  max_correspondences: 120
  prior_pose_weight: 0.05
  prior_trans_weight: 1.0
  smoothness_weight: 0.05
  acceleration_weight: 0.0
  shape_weight: 0.001
  # The pull toward the tracker's shape (betas), per unit^2: the shape stays the tracker's.
  prior_shape_weight: 1.0
  pose_norm_weight: 0.0001
  penetration_weight: 3000.0
  # Vertices within this distance of the object at the warm start are penetration candidates;
  # a vertex that moves deeper than this during one solve escapes the term (fitter.h).
  penetration_margin_m: 0.01
  # Outside candidates within near_surface_m of the surface give the solver's model a row of
  # near_surface_scale times the penetration weight: it shortens the steps that would push a
  # finger into the object, and leaves the energy and its minima unchanged (fitter.h).
  near_surface_m: 0.002
  near_surface_scale: 0.01
  # Whether the shape (betas) is fitted; off, it stays at the tracker's (held by the prior anyway).
  optimize_shape: false
  # Levenberg-Marquardt iteration caps of the rigid and the full stage.
  rigid_max_iterations: 10
  full_max_iterations: 60
  # Whether a warm-started frame runs the rigid stage too (the paper's two stages); off, a warm
  # frame goes straight to the full stage.
  rigid_stage_when_warm: false
  # Ceres' convergence tolerances: relative cost decrease and relative step size.
  function_tolerance: 1.0e-2
  parameter_tolerance: 1.0e-8
  # Levenberg-Marquardt's first trust-region radius: 10 damps the first step a little (Ceres'
  # default, 1e4, is all but undamped, and on contact frames overshot into the object).
  initial_trust_region_radius: 10.0
  # The fit's budget in work: residual rows evaluated, summed over its iterations (about 0.55 us
  # of CPU a row on the README's host, so 25000 rows are about 14 ms). It counts work, not time,
  # so a frame stops at the same point on every run and host. Past it, or past
  # full_max_iterations, the solve's best point goes out as `degraded` (budget_exhausted),
  # counted by `toch eval`; the next frame warm-starts from it.
  work_budget_rows: 25000
  # The real-time guard: the fit's own thread CPU time, for a host much slower than the README's.
  # It ends a fit the same way, but how much CPU time the same work takes depends on the host's
  # load; `toch eval` counts its hits apart (none on the README's host).
  time_budget_ms: 25.0
  # A fit farther than this from the tracker (MPJPE, metres) is `degraded`.
  max_deviation_m: 0.05
  # A correspondence whose target lies farther than this from its hand point on the tracker's
  # (smoothed) hand is dropped, metres (0: none): it stops the fit from following the denoiser's
  # memory of a contact that the hand is leaving. The gate of the first frames of a stream, and
  # of every frame with `gate` off (above); it must exceed the tracker's error after smoothing
  # (fitter.h).
  correspondence_gate_m: 0.025

# Trackers that send keypoints or vertices instead of parameters (docs/PROTOCOL.md): each stream's
# hand is fitted to them within the joints' anatomical limits, warm-started from its previous
# frame (filter/include/toch/filter/keypoint_fitter.h).
observation:
  # Standard deviation of a keypoint at confidence 1 (and of a vertex), metres.
  keypoint_sigma_m: 0.005
  # How far a finger joint may turn from one frame to the next, one standard deviation, radians.
  temporal_sigma_rad: 0.3
  # How far a finger joint strays from rest, one standard deviation, radians.
  rest_sigma_rad: 1.0
  # Standard deviation of the shape coefficients (unitless).
  shape_sigma: 1.0
  # Frames over which a stream's hand shape is estimated before it is held (0: never estimated).
  shape_frames: 10
  # How far a joint may pass its anatomical limits, one standard deviation, radians (a stiff wall).
  limit_sigma_rad: 0.02
  # How far a joint may turn about its twist axis, one standard deviation, radians.
  off_axis_sigma_rad: 0.05
  # Bound on every articulation angle (axis-angle component), radians.
  articulation_bound_rad: 1.8
  # Solver iterations on a stream's first frame and on the frames after it.
  first_max_iterations: 100
  warm_max_iterations: 10

# Objects registered at start-up, id: mesh path (OBJ/PLY, closed, in the object's frame).
# Trackers can also register meshes in-band on the `object` topic.
objects: {}

# The hand models frames are posed with (--hand and --hand-left override these; docs/HAND_MODEL.md).
# Empty: the embedded hand. `model` poses right hands, and left ones mirrored unless `left_model`
# is given: a .tochhand from `toch hand import-mano` (MANO_RIGHT.pkl, MANO_LEFT.pkl). The shipped
# weights serve any model through a template map; weights from `toch train --hand` serve theirs.
hand:
  model: ""
  left_model: ""
