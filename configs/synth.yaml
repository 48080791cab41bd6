# toch synth: the synthetic hand-object dataset (docs/DATA.md).
# Usage: toch synth --config configs/synth.yaml --out data/synth [--seed K] [--object-mesh PATH]...
# Every key is optional; an absent key keeps the default written here. Unknown keys are errors.
# Units: metres, radians, seconds.

# The dataset seed: every object, sequence and noise draw derives from it (same seed, same bytes).
seed: 1
# Worker threads (0: every hardware thread). The output does not depend on it.
num_threads: 0
# Every N-th frame enters the raw MPJPE of each noise set reported in manifest.json.
mpjpe_frame_stride: 5

# How each clean sequence is synthesised (approach, grasp, hold while the object moves, release,
# retreat).
sequence:
  # Frame rate, frames per second.
  fps: 30
  # Each sequence lasts a uniform draw in [min, max] seconds.
  min_duration_s: 2.0
  max_duration_s: 6.0
  # The hand approaches from (and retreats to) a uniform draw in [min, max] metres along the
  # surface normal of the grasp.
  min_approach_distance_m: 0.10
  max_approach_distance_m: 0.15
  # Relative frequencies of the grasp types (power: palm and fingers; precision: fingertip pinch
  # or tripod; lateral: thumb against the curled index finger's side).
  power_weight: 0.5
  precision_weight: 0.3
  lateral_weight: 0.2
  # Probability that a sequence has a left hand (the mirrored right hand).
  left_hand_probability: 0.5
  # Shape coefficients betas ~ N(0, 1), clipped to +-this.
  max_abs_beta: 2.0
  # During the hold the object turns by up to this angle (radians) and moves by up to this
  # distance (metres), smoothly (minimum-jerk), the hand fixed in the object's frame.
  max_hold_rotation_rad: 1.0
  max_hold_translation_m: 0.25
  # A finger segment touches the object within this signed distance, metres.
  touch_distance_m: 0.002
  # A closing step that penetrates deeper than this (metres) is halved.
  step_penetration_m: 0.0004
  # A grasp is accepted only when no hand vertex is deeper inside the object than this, metres.
  max_penetration_m: 0.001
  # A power grasp needs at least this many touching finger segments (of 15).
  min_power_segments: 3
  # Surface points tried per seed before another seed is drawn.
  max_attempts: 12

# Splits by object family: the test families are never seen in training.
# Families: sphere, ellipsoid, rounded_box, cylinder, capsule, cone, torus, mug, bottle, bowl.
splits:
  train:
    # Sequences in this split (0 skips it). 300 sequences of 2-6 s are about 36k frames.
    num_sequences: 300
    # Procedural objects per family, each with its own random dimensions (3-25 cm).
    objects_per_family: 4
    # The families this split draws from.
    families: [sphere, ellipsoid, rounded_box, cylinder, capsule, cone, torus]
  val:
    num_sequences: 30
    objects_per_family: 4
    families: [bowl]
  test:
    num_sequences: 60
    objects_per_family: 4
    families: [mug, bottle]

# The split that the meshes given with --object-mesh join (train, val or test).
user_mesh_split: test

# The noise sets; each sequence is written once per set, under <split>/<set>/.
noise:
  # The sets to write, among T0.01, T0.02, R-low, R-high, B and tracker.
  sets: [T0.01, T0.02, R-low, R-high, B, tracker]
  # Sigma on trans of T0.01 (and B) and of T0.02, metres (the paper's T sets).
  t_low_sigma_m: 0.01
  t_high_sigma_m: 0.02
  # Sigma on the articulation pose[3:48] of R-low (and B) and R-high, radians, calibrated so that
  # the raw 21-keypoint MPJPE is the paper's 4.58 mm and 7.53 mm (docs/DATA.md).
  r_low_sigma_rad: 0.083
  r_high_sigma_rad: 0.137
  # Sigma on the global orientation pose[0:3] of B, radians.
  b_global_orient_sigma_rad: 0.05
  # The tracker-like set: correlated drift, jitter bursts and dropouts.
  tracker:
    # i.i.d. sigma per frame on trans (metres), the articulation and the global orientation
    # (radians).
    trans_sigma_m: 0.002
    articulation_sigma_rad: 0.01
    global_orient_sigma_rad: 0.0
    # Ornstein-Uhlenbeck drift: stationary sigma on trans (metres), the articulation and the
    # global orientation (radians), and its correlation time (seconds).
    drift_trans_sigma_m: 0.008
    drift_articulation_sigma_rad: 0.05
    drift_global_orient_sigma_rad: 0.03
    drift_time_constant_s: 0.5
    # Jitter bursts: start rate (per second), duration (seconds), extra i.i.d. sigma on trans
    # (metres) and on the articulation (radians).
    burst_rate_hz: 0.3
    burst_duration_s: 0.3
    burst_trans_sigma_m: 0.01
    burst_articulation_sigma_rad: 0.08
    # Dropouts (the tracker repeats its last output): start rate (per second) and length in
    # frames, a uniform draw in [min, max].
    dropout_rate_hz: 0.4
    min_dropout_frames: 2
    max_dropout_frames: 8

# The hand model the grasps are planned and posed with (--hand overrides it; docs/HAND_MODEL.md).
# Empty: the embedded hand. Left-hand sequences mirror it.
hand:
  model: ""
