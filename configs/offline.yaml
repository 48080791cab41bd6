# `toch refine-offline REC --out REC2 --config configs/offline.yaml` and `toch transfer`: TOCH's
# offline pipeline over whole recordings (filter/include/toch/filter/offline.h). Every key is
# optional; the value shown is the default used when it is absent. Units: metres, radians.

model:
  # The denoiser's weights: the offline (bidirectional) model, or a streaming one, which is then
  # unrolled over each window.
  weights: models/offline/weights.pt
  # LibTorch intra-op threads for the denoiser; 0 leaves torch's default.
  torch_threads: 1

first_pass:
  # The causal refiner that runs over the recording first (filter/offline.h, "First pass"): the
  # refiner sections of this live config (model, refiner, smoothing, fusion, field, fitter) run
  # unchanged, as `toch refine` runs them, and the stages below refine its output. "" turns the
  # first pass off: they refine the tracker's frames, as the paper does. `toch eval` replaces it
  # with its own stream.config, so that `offline` refines what `stream` scores; `toch transfer`
  # has none.
  config: configs/live.yaml

denoiser:
  # Whether the bidirectional denoiser runs. false: the batch fit follows the field of the hands
  # it refines, those of the first pass, whose contacts the streaming denoiser already corrected.
  # On the val split (docs/EVAL.md) the bidirectional model on top of the first pass bent its
  # fingers (R-low MPJPE 3.71 -> 7.10 mm); without it every set scored better than the first
  # pass. `toch transfer` always denoises.
  enabled: false
  # Frames per denoiser window (the authors' 30) and frames between window starts (their 15).
  # The last window ends at the last frame; a shorter sequence is one window.
  window: 30
  stride: 15
  # How a frame covered by several windows gets its field: most_central takes the window in which
  # the frame is most central (one network output, the most context on both sides); average takes
  # the mean c_prob and the c_prob-weighted mean d and y over the windows.
  blend: most_central
  # At most this many decoder queries per frame (a seeded, even subset); 0 queries every point in
  # the query region.
  max_queries: 0
  # Seed of the choice of the encoder's points among the object's samples.
  seed: 0

sampling:
  # Object surface samples the fields are computed at, drawn once per object with this seed.
  num_points: 2000
  seed: 0

field:
  # Correspondences farther than this are dropped (TOCH's 0.10 m).
  max_distance_m: 0.10

fit:
  # Object points whose denoised correspondence probability is at least this are fitted; at most
  # max_correspondences per frame (an even stride, their weight scaled to keep the balance).
  contact_threshold: 0.5
  max_correspondences: 400
  # Weights of the batch energy (offline.h): correspondence per m² and point (the authors' 20);
  # the prior toward the tracker's pose (per rad²) and translation (per m²); pose smoothness
  # between consecutive frames (the authors' 0.05); 21-keypoint acceleration per (m/frame²)²
  # (their 1.0); the shared shape (their 1e-3); finger pose norm (their 1e-4).
  correspondence_weight: 20.0
  prior_pose_weight: 0.01
  prior_trans_weight: 1.0
  smoothness_weight: 0.05
  acceleration_weight: 1.0
  shape_weight: 0.001
  # The pull of the shared shape toward the tracker's mean shape (betas), per unit^2, as the live
  # fitter's fitter.prior_shape_weight; 0 (the authors') pulls it toward the mean hand only.
  # Chosen on the val splits of three dataset seeds (docs/EVAL.md): with 0 the shape drifted to
  # meet a few frames' contacts (seed 2's tracker set 13.06 mm for the first pass, 13.51 mm after
  # the batch fit); 1 lowered the mean MPJPE of every set and left the batch fit behind the first
  # pass on 9 of the 54 set-metric-seed scores, against 14.
  prior_shape_weight: 1.0
  pose_norm_weight: 0.0001
  # Whether the one shape shared by all frames is fitted (else the tracker's mean shape).
  optimize_shape: true
  # Penetration penalty per m² of depth and vertex; 0 turns it off, as the authors have it (toch
  # transfer uses transfer.penetration_weight instead). Candidates: vertices within
  # penetration_margin_m of the object at the pose refined. Chosen on the val split (docs/EVAL.md):
  # against 0, 1000 (the live fitter's) lowered every set's IV (B 0.0082 -> 0.0068 cm³) with the
  # MPJPE unchanged; 5000 lowered it on five sets more and raised C-IoU on three (T0.01 31.2 ->
  # 31.8 %).
  penetration_weight: 5000.0
  penetration_margin_m: 0.005
  # 0: all frames in one joint Ceres problem (sparse; about a second for a few hundred frames).
  # > 0: overlapping windows of this many frames every `stride`, solved in order, the frames
  # shared with earlier windows held fixed.
  window: 0
  stride: 15
  # Levenberg-Marquardt iterations of stage 1 (wrist orientations and translations only) and of
  # stage 2 (everything).
  rigid_max_iterations: 20
  full_max_iterations: 50
  # A fitted frame farther than this from the tracker's (MPJPE, metres) is replaced by the
  # tracker's frame, as the online refiner does (0: no guard).
  max_deviation_m: 0.05
  # Ceres' convergence tolerances: relative cost decrease and relative step size.
  function_tolerance: 1.0e-6
  parameter_tolerance: 1.0e-8
  # Ceres' threads.
  num_threads: 1

transfer:
  # `toch transfer` encodes the fields of this stream of the source recording: clean (the paper
  # transfers the source grasp itself) or noisy.
  stream: clean
  # The fit's penetration weight for a transfer: the target differs from the source, so the
  # source's hand may start inside it. On tests/offline_test.cc's cylinders (a target 3 mm wider)
  # with the shipped offline model, 100 left more than the test's 2 mm bound of penetration, 1000
  # less.
  penetration_weight: 1000.0

# The hand models (--hand and --hand-left override these): configs/live.yaml documents the keys.
hand:
  model: ""
  left_model: ""
