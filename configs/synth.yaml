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

# How each clean sequence is synthesised (approach, grasp, sometimes a regrasp, hold while the
# object moves, release, retreat).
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
  # Probability that a sequence has a left hand (the mirrored right hand).
  left_hand_probability: 0.5
  # Shape coefficients betas ~ N(0, 1), clipped to +-this.
  max_abs_beta: 2.0
  # The approach and the retreat follow a direction tilted from the surface normal by up to this
  # angle (radians); the straight normal where the tilted path would touch the object.
  max_approach_tilt_rad: 0.6
  # During the hold the hand carries the object (fixed in the hand): it lifts it upwards by a
  # uniform draw in [min, max] metres, then transports it by up to max_hold_translation_m and
  # turns it by up to max_hold_rotation_rad (radians), smoothly (minimum-jerk).
  min_lift_m: 0.05
  max_lift_m: 0.15
  max_hold_rotation_rad: 1.0
  max_hold_translation_m: 0.25
  # Planned grasp attempts (surface points whose thickness suits the drawn type) per seed before
  # another seed is drawn.
  max_attempts: 12
  # The share of sequences (palm supports excepted) in which the hand lets go of its first grasp
  # before the lift and takes a second one of the same type elsewhere on the object (the phase
  # `regrasp`, between grasp and hold; docs/DATA.md). 0 disables it.
  regrasp_probability: 0.2
  # The grasp types (Feix et al.'s taxonomy; docs/DATA.md). Each has a relative frequency
  # (weight >= 0; 0 never draws it) and the range of the object's thickness at the grasp point
  # (metres: the extent along the surface normal of the object within 2 cm of the normal's line)
  # where it applies.
  grasps:
    # Palm and fingers wrap a thick object, the thumb abducted.
    large_wrap: {weight: 0.18, min_thickness_m: 0.045, max_thickness_m: 0.11}
    # Palm and fingers wrap a thinner object, the thumb adducted.
    medium_wrap: {weight: 0.18, min_thickness_m: 0.015, max_thickness_m: 0.05}
    # Palm and spread fingers round a ball-like part.
    power_sphere: {weight: 0.12, min_thickness_m: 0.04, max_thickness_m: 0.11}
    # The pads of thumb, index and middle finger.
    precision_tripod: {weight: 0.12, min_thickness_m: 0.015, max_thickness_m: 0.08}
    # The pads of thumb and index finger.
    pinch: {weight: 0.12, min_thickness_m: 0.005, max_thickness_m: 0.06}
    # The thumb's pad against the side of the curled index finger.
    lateral: {weight: 0.10, min_thickness_m: 0.005, max_thickness_m: 0.035}
    # The four fingers curl round a handle or a rim, without the thumb.
    hook: {weight: 0.08, min_thickness_m: 0.008, max_thickness_m: 0.05}
    # The object rests on the open palm (held from below).
    palm_support: {weight: 0.10, min_thickness_m: 0.03, max_thickness_m: 0.25}
  # The grasp planner (replay/grasp_planner.h): per-joint closing, then a refinement by
  # optimisation, then the acceptance rules.
  planner:
    # A closing step that takes a digit deeper than this (metres) into the object or into
    # another part of the hand is halved.
    step_penetration_m: 0.0004
    # Rounds of the refinement (0: none), each re-linearising the surface, and solver iterations
    # per round.
    refine_rounds: 2
    refine_iterations: 12
    # What a grasp must pass to be kept.
    acceptance:
      # A hand vertex touches the object within this signed distance, metres.
      contact_distance_m: 0.002
      # Contacts per touching part in the force-closure test.
      max_contacts_per_part: 4
      # The deepest hand-object intersection, both ways (hand in object, object in hand), and
      # the deepest self-penetration, metres.
      max_penetration_m: 0.001
      max_self_penetration_m: 0.001
      # Force closure: Coulomb friction, the friction cone's edges, the soft contact's patch
      # radius for its torsional friction (metres), and the margin that the grasp wrench space
      # must hold round the origin (unit total normal force; torques over the object's radius).
      friction: 0.5
      cone_edges: 8
      torsion_radius_m: 0.005
      force_closure_margin: 0.001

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
