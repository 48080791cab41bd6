# `toch eval --config configs/eval.yaml`: the quality benchmark (docs/EVAL.md). Every key is
# optional; the value shown is the default used when it is absent. Relative paths are read from
# the current folder. Units: millimetres where a key names `_mm`, Hz where it names `_hz`.

# --- The methods ------------------------------------------------------------------------------

# `stream` (the refiner) and `fit_only` (the same refiner with the observed field in place of the
# denoised one) run the refiner of this file, the one `toch refine` ships with: its `model`,
# `refiner`, `smoothing`, `field` and `fitter` sections, unchanged on every noise set (every key is
# documented there; its endpoints are not used). Its refiner.lookahead must be 0. One source of
# truth: what is scored is what runs live.
stream:
  config: configs/live.yaml

model:
  # The offline (bidirectional) denoiser of method `offline` (RefineOffline, filter/offline.h).
  # Missing: `offline` is reported as missing.
  offline: models/offline/weights.pt

# The offline refinement (RefineOffline, filter/offline.h).
offline:
  # Its config: denoiser windows, sampling, field and the batch fit, every key documented there;
  # its `model.weights` is replaced by `model.offline` above. Missing: `offline` is reported as
  # missing.
  config: configs/offline.yaml

# The One Euro baselines (filter/one_euro.h), tuned on the `tune_split` split: every triple of
# the grid min_cutoff_hz x beta x articulation_min_cutoff_hz is run on the validation recordings
# and the triple with the lowest MPJPE (21 keypoints, mm, every frame) is used on the test split.
# `one_euro` takes a choice per noise set, on that set's recordings (the best a user who knows the
# tracker's noise can do); `one_euro_pooled` one choice on every set's recordings together (what a
# user deploys); `one_euro_adaptive` see below. None changes `stream` or `fit_only`. beta is per
# unit of speed (s/m for translation, s/rad for rotation).
one_euro:
  min_cutoff_hz: [0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0]
  beta: [0.0, 0.1, 1.0, 10.0, 100.0]
  # The finger joints' own cut-off at rest, Hz (0: min_cutoff_hz), a third axis of the grid. One
  # cut-off for the whole hand is a compromise between noises that differ: the R sets jitter the
  # fingers on an exact wrist, the T sets the reverse. On the val split the tuning picks slow
  # fingers under a fast wrist for the R sets and the reverse for the T sets.
  articulation_min_cutoff_hz: [0.0, 1.0, 2.0, 4.0, 8.0, 16.0]
  # Cut-off of the speed estimate, Hz (the filter's default).
  derivative_cutoff_hz: 1.0
  # The split of `--data` to tune on; a set without recordings there keeps the filter's defaults
  # (1 Hz, beta 0), as does every set when only --recordings are given.
  tune_split: val
  # At most this many recordings per set, the first by name (0: all); --max-sequences caps it too.
  tune_max_sequences: 10
  # `one_euro_adaptive`: the same grid, tuned once on every set's recordings together, with
  # cut-offs that adapt to each stream's own jitter (filter/one_euro.h): a grid point's cut-offs
  # hold at this reference noise (standard deviation per frame and coordinate), and scale as
  # (reference / estimate)^(2/3) within the bounds.
  adaptive:
    trans_m: 0.005
    global_orient_rad: 0.02
    articulation_rad: 0.05
    lowest_cutoff_hz: 0.1
    highest_cutoff_hz: 16.0
    # Frames the jitter is estimated over.
    window_frames: 30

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
