# Training the TOCH denoiser: `toch train --config configs/train.yaml [--resume CKPT | --init
# WEIGHTS]` (--init fine-tunes: it starts from the weights' parameters with a fresh optimiser
# and step count, for example the shipped model on a user's own recordings), and
# `toch train --config configs/train.yaml --evaluate WEIGHTS` to evaluate weights on the val and
# test splits only. These are the settings of the shipped model. Every key is optional: an absent
# key takes the built-in default of its options struct (filter/include/toch/filter/training.h,
# network.h, field_dataset.h). Units are metres.

# The output folder of `toch synth` (objects/, <split>/<set>/*.tochrec, manifest.json).
data_dir: data/synth
# Split folders under data_dir.
train_split: train
val_split: val
test_split: test
# The noise sets trained and validated on, pooled (the authors train on balanced noise, B). The
# shipped model pools four. Measured with the earlier d loss (d_scale 10): on B alone it denoised
# near-clean R-low input as if it were B (test y 3.51 -> 4.56 mm); pooled, 3.51 -> 3.65 mm, while
# on test/B d went 6.95 -> 7.10 mm, d in contact 8.04 -> 7.77 mm and y 10.04 -> 9.90 mm
# (models/streaming's card). T0.01 (inside B) and tracker are held out as noise types.
noise_sets: [B, T0.02, R-low, R-high]
# Noise sets evaluated on the val and test splits at the end, each on its own (default:
# noise_sets).
eval_noise_sets: [B, T0.01, R-low, R-high]
# Per noise set, the One Euro filter that each noisy hand passes through, in the object's frame,
# before its field is computed, as the refiner's `smoothing` block does before its network reads
# the field: `SET: {min_cutoff_hz: 4.0, beta: 0.0}`, with the keys of `smoothing`
# (configs/live.yaml). A set not named is not smoothed; a name in neither noise_sets nor
# eval_noise_sets is an error. Applied after train_noise_scale. The shipped model smooths nothing:
# trained with each set's `toch eval` One Euro choice (B 4 Hz; T0.02 2 Hz, beta 1, fingers 16 Hz;
# R-low 16 Hz, beta 0.1, fingers 2 Hz; R-high 16 Hz, beta 0.1, fingers 1 Hz), which `stream`
# shares, the refiner's MPJPE fell but so did its C-IoU (val, 6 sequences a set, MPJPE mm /
# C-IoU %): B 10.5 / 19.4 -> 9.75 / 15.2, R-high 7.36 / 29.2 -> 5.95 / 27.1, T0.01 9.42 / 34.0 ->
# 8.44 / 29.2.
input_smoothing: {}
# On the train split only, each noisy hand's deviation from its clean hand (pose, shape,
# translation) is multiplied by this before its field is computed (1: as recorded); val and the
# evaluation keep the recorded noise. The synthetic noise is added to these coordinates, so 1.5
# trains on the same noise 1.5 times as strong. The refiner smooths the hand before the network
# reads it, and a network trained on rougher input than it is given held the fit to contact
# better. Against 1 (val, 6 sequences a set, the refiner's MPJPE mm / IV cm^3 / C-IoU %):
# B 10.5 / 0.0024 / 19.4 -> 10.7 / 0.0043 / 21.1, R-high 7.36 / 0.0010 / 29.2 -> 7.31 / 0.0014 /
# 31.3, T0.01 9.42 / 0.0016 / 34.0 -> 9.01 / 0.0023 / 36.6, T0.02 13.9 / 0.0072 / 10.4 -> 14.0 /
# 0.0036 / 11.0, R-low 6.40 / 0.0006 / 41.0 -> 6.27 / 0.0005 / 44.2, tracker 13.6 / 0.212 / 11.0
# -> 13.6 / 0.193 / 11.9; degraded frames rose from 8 to 40 of 4446. 2.0 was worse than 1.5
# (B 10.5 / 0.0039 / 21.0, R-high 7.63 / 0.0019 / 24.8, T0.01 9.01 / 0.0031 / 32.4).
train_noise_scale: 1.5
# Read at most this many recordings per split and set (0: all), for smoke runs.
max_sequences: 0
# Where the weights (weights.pt), the checkpoint (checkpoint.pt) and model_card.md go.
out_dir: models/streaming
# Optimiser steps in all (a resumed run continues up to this count): one cosine cycle. Longer
# was worse. One cycle of 6000 steps took the val loss from 0.727 to 0.647, yet the field that
# the end-of-run evaluation streams over whole sequences got worse on every measure (test/B mask
# F1 0.807 -> 0.736, d in contact 5.81 -> 6.52 mm, y 9.59 -> 11.27 mm); so did 3600 more steps
# from the shipped weights (--init, learning rate 8e-4: test/B F1 0.738, y 11.11 mm; the
# refiner's C-IoU on val, 30 sequences, B 28.3 -> 21.1 %, R-low 42.7 -> 29.2 %). The val loss
# scores windows of `data.window` frames, each from a fresh state; the refiner steps the model
# over whole sequences of up to 180.
steps: 2400
# Validate every this many steps, on val_batches fixed batches of the val split.
val_interval: 250
val_batches: 4
# Write the checkpoint and the weights every this many steps.
checkpoint_interval: 250
# Seed of the parameters' initialisation (torch::manual_seed) and of the batches.
seed: 0
# Torch (and OpenBLAS) threads: both cores of this machine. Measured here with the other cores
# busy (load ~4), 2 threads took 7.2 s per step and 1 thread 1.2 s: use 1 on a shared machine.
num_threads: 1

model:
  # streaming: causal, unidirectional GRUs stepped frame by frame (the refiner's model);
  # offline: the authors' bidirectional GRUs over a window.
  variant: streaming
  # Per-point widths: a quarter of the authors' (32, 64, 128, 256 / 128, 64, 32 / 32). One
  # streaming step takes about 1.1 ms on one core (bench/network_benchmark.cc; target 4 ms), and
  # at 2400 steps this model was closer to the clean field than the half-width one on test/B and
  # test/T0.01 in all but y (the table in models/streaming/model_card.md), in half the time.
  encoder_widths: [8, 16, 32, 64]
  decoder_widths: [32, 16, 8]
  # The last block, which reads the mask's sigmoid and yields y and d.
  head_width: 8
  # Beyond the paper: each query also reads the noisy field at its own point, and y and d are
  # residual on it (network.h). The model starts near the identity and learns the correction;
  # the authors' pure auto-encoder (false) was worse than its input after 500 steps here.
  decoder_reads_input: true
  # Beyond the paper: each query also reads the trace of its input, an exponentially weighted
  # mean over past frames (two-sided for the offline model), with this decay per frame, and a
  # learned blend picks the residual's base between the input and its trace (network.h). 0.9
  # weighs the last ~10 frames (1/(1-0.9)); 0 is no trace. With the fitter's correspondence gate,
  # 0.9 was the better refiner model on val than 0.8 (B, 15 sequences: MPJPE 9.06 -> 8.61 mm,
  # C-IoU 19.2 -> 22.9 %; models/streaming/model_card.md). Without the gate, 0.9 had left more
  # frames degraded: the longer memory held the contact past the release.
  trace_decay: 0.9
  # Per-frame sizes, the authors' (cheap: they run once per frame).
  encoder_gru_hidden: 256
  latent_dim: 64
  decoder_gru_hidden: 128
  # Object points the encoder reads per frame (the authors': 2000). 256 keeps a streaming step
  # near 2.5 ms and a training step's activations small enough to stay fast.
  encoder_points: 256
  # Decoder queries per frame in training, at most (the authors': 2000).
  query_points: 256
  # Query only points within this distance of an input correspondence (0: all points, as the
  # authors). The data's query region uses the same radius.
  query_radius: 0.02

data:
  # Surface samples per object, drawn once (the authors': 8000; 4000 holds the encoder's and
  # the decoder's points of a frame disjointly and halves the field cache).
  object_samples: 4000
  sample_seed: 0
  # Correspondences farther than this are dropped in inputs and targets.
  max_distance: 0.10
  # Frames whose clean wrist is farther than this from the object are dropped (the authors').
  max_wrist_distance: 0.15
  # Window length and stride, frames (the authors': 30 and 15). Longer windows, with batch_size
  # 2, made a closer field on B but not a better refiner. On test/B, 60 (stride 30) took d in
  # contact 5.81 -> 5.66 mm and y 9.59 -> 9.52 mm, and 90 (stride 30) 5.45 mm and 9.28 mm, while
  # R-low's y went 3.94 -> 4.03 and 4.38 mm. The refiner on val (30 sequences a set, stream MPJPE
  # mm / C-IoU %), 30 -> 60 -> 90: B 9.17 / 28.3 -> 9.32 / 27.6 -> 8.95 / 27.5, T0.02 12.62 /
  # 19.1 -> 12.87 / 18.6 -> 12.15 / 19.8, R-low 5.02 / 42.7 -> 5.11 / 44.1 -> 5.16 / 36.8,
  # R-high 5.86 / 32.9 -> 5.92 / 34.0 -> 5.91 / 28.6.
  window: 30
  stride: 15

optimizer:
  # Adam (the authors': 8e-4 and 1e-6).
  learning_rate: 8.0e-4
  weight_decay: 1.0e-6
  # Cosine annealing with warm restarts: the first cycle's length in steps, the factor by which
  # each cycle grows, and the learning rate at the end of a cycle.
  restart_period: 2400
  restart_multiplier: 2
  min_learning_rate: 1.0e-6

batch:
  # Windows per batch (the authors': 32); every pointwise layer runs on batch x window frames.
  batch_size: 4
  # A random global rotation per window (the field is invariant to it).
  random_rotation: true
  # Time reversal: 0.5 for the offline model (the authors'); must be 0 for a streaming model.
  time_reversal_probability: 0.0

loss:
  # BCE on c with this positive weight, + y_weight x MSE(y), + d_weight x weighted MSE of
  # d_scale x d (paper Eq. 3-4; the authors' 6, 20, 5 and 10). The authors' 6 offsets the few
  # positives among all 2000 points; the query region already keeps only points near the hand
  # (about a quarter positive), and with 6 the mask's optimum at a 0.5 threshold is "all
  # positive" (measured: recall 0.98, precision 0.22). 1 keeps c_prob calibrated.
  positive_weight: 1.0
  # The authors' 20 and 5 leave the y and d terms at a hundredth and a tenth of the BCE here
  # (y in metres: 20 x 5e-4), and a model trained with them made y worse than its input
  # (test/B: 17.2 -> 22.5 mm after 2500 steps). 2000 is 20 x MSE of y in decimetres, as d is.
  y_weight: 2000.0
  # d_scale also sharpens the softmax weights of the d term, exp(-|d_scale x d|): with the
  # authors' 10 a point at 10 cm weighs a third of one in contact; with 300 one at 1 cm weighs a
  # twentieth and one at 3 cm a ten-thousandth. The d term is spent on the points within a few
  # millimetres of the hand, the ones that decide contact and that the fit weighs most (fitter
  # correspondence_falloff_m). d_weight keeps the term's size: 50 x (10/300)^2. Against
  # (10, 50), test/B d in contact went 7.77 -> 5.79 mm, and on val (6 sequences a set) the
  # refiner's C-IoU rose and its MPJPE fell on every set but tracker (B 16.5 -> 19.3 %,
  # 10.8 -> 10.5 mm; tracker 11.6 -> 11.0 %, 13.6 mm both): models/streaming/model_card.md.
  d_weight: 0.0556
  d_scale: 300.0

evaluation:
  # Object points at which noisy and denoised fields are compared (the inference size).
  num_points: 2000
  # A clean point is in contact when |d| <= this (the paper's C-IoU: 2 mm).
  contact_distance: 0.002
  # A denoised point has a correspondence when its probability exceeds this.
  threshold: 0.5
