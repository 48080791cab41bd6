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
# shipped model pools four: trained on B alone, it denoised near-clean R-low input as if it were
# B and made its y worse (test/R-low 3.51 -> 4.56 mm; pooled 3.65 mm), while pooled it denoised
# B about as well. T0.01 (inside B) and tracker are held out as noise types.
noise_sets: [B, T0.02, R-low, R-high]
# Noise sets evaluated on the val and test splits at the end, each on its own (default:
# noise_sets).
eval_noise_sets: [B, T0.01, R-low, R-high]
# Per noise set, the One Euro filter that each noisy hand passes through, in the object's frame,
# before its field is computed, as the refiner's `smoothing` block does before its network reads
# the field: `SET: {min_cutoff_hz: 4.0, beta: 0.0}`, with the keys of `smoothing`
# (configs/live.yaml). A set not named is not smoothed; a name in neither noise_sets nor
# eval_noise_sets is an error. Applied after train_noise_scale. The shipped model smooths nothing:
# trained with each set's `toch eval` One Euro choice (which `stream` shares), the refiner's MPJPE
# on the val split fell but so did its C-IoU.
input_smoothing: {}
# On the train split only, each noisy hand's deviation from its clean hand (pose, shape,
# translation) is multiplied by this before its field is computed (1: as recorded); val and the
# evaluation keep the recorded noise. The synthetic noise is added to these coordinates, so 1.5
# trains on the same noise 1.5 times as strong. The refiner smooths the hand before the network
# reads it, and a network trained on rougher input than it is given held the fit to contact
# better. 1.5, chosen on the val split over 1-2: against 1, the refiner's C-IoU rose on every set
# at about the same MPJPE; 2 was worse.
train_noise_scale: 1.5
# Below train_noise_scale, each recording of the train split draws its own scale, uniformly
# between this and train_noise_scale (seeded by `seed`), so that the network sees every noise
# level up to the top one, down to a clean hand at 0. Equal to train_noise_scale (its default
# when absent): one scale for every recording. 0 was tried, for a network that leaves a nearly
# clean hand alone and corrects noisy fingers: on the val split it lowered the refiner's C-IoU
# (T0.01 31.2 -> 28.3 %, B 29.0 -> 25.8 %), and given a share on finger noise (the fusion's
# finger_lever_m 0.05, configs/live.yaml) it still took R-high from 4.64 to 5.35 mm, where the
# shipped model took it to 5.66 and the fit without a denoiser scores 4.64.
train_noise_scale_min: 1.5
# Read at most this many recordings per split and set (0: all), for smoke runs.
max_sequences: 0
# Where the weights (weights.pt), the checkpoint (checkpoint.pt) and model_card.md go.
out_dir: models/streaming
# Optimiser steps in all (a resumed run continues up to this count): one cosine cycle. Longer
# was worse: more steps (a longer cycle, or a fine-tune of these weights) lowered the val loss
# but made the field streamed over whole sequences worse on every measure, and the refiner with
# it. The val loss scores windows of `data.window` frames, each from a fresh state; the refiner
# steps the model over whole sequences of up to 180.
steps: 2400
# Validate every this many steps, on val_batches fixed batches of the val split.
val_interval: 250
val_batches: 4
# Write the checkpoint and the weights every this many steps.
checkpoint_interval: 250
# Seed of the parameters' initialisation (torch::manual_seed) and of the batches.
seed: 0
# Torch (and OpenBLAS) threads. Use 1 on a machine shared with other work: with every core busy,
# 2 threads were six times slower per step than 1.
num_threads: 1

model:
  # streaming: causal, unidirectional GRUs stepped frame by frame (the refiner's model);
  # offline: the authors' bidirectional GRUs over a window.
  variant: streaming
  # Per-point widths: a quarter of the authors' (32, 64, 128, 256 / 128, 64, 32 / 32). One
  # streaming step takes about 1 ms on one core (bench/network_benchmark.cc; target 4 ms), and
  # at 2400 steps this model was closer to the clean field than the half-width one on test/B and
  # test/T0.01 in all but y, in half the training time.
  encoder_widths: [8, 16, 32, 64]
  decoder_widths: [32, 16, 8]
  # The last block, which reads the mask's sigmoid and yields y and d.
  head_width: 8
  # Beyond the paper: each query also reads the noisy field at its own point, and y and d are
  # residual on it (network.h). The model starts near the identity and learns the correction;
  # the authors' pure auto-encoder (false) was worse than its input within the training budget.
  decoder_reads_input: true
  # Beyond the paper: each query also reads the trace of its input, an exponentially weighted
  # mean over past frames (two-sided for the offline model), with this decay per frame, and a
  # learned blend picks the residual's base between the input and its trace (network.h). 0.9
  # weighs the last ~10 frames (1/(1-0.9)); 0 is no trace. With the fitter's correspondence gate,
  # 0.9 made the better refiner on the val split than 0.8 (lower MPJPE, higher C-IoU on B);
  # without the gate, the longer memory held the contact past the release.
  trace_decay: 0.9
  # Per-frame sizes, the authors' (cheap: they run once per frame).
  encoder_gru_hidden: 256
  latent_dim: 64
  decoder_gru_hidden: 128
  # Object points the encoder reads per frame (the authors': 2000). 256 keeps a streaming step
  # cheap and a training step's activations small enough to stay fast.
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
  # Window length and stride, frames (the authors': 30 and 15). Longer windows (60 and 90 frames)
  # made a closer field on B but not a better refiner on the val split.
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
  # (10, 50), test/B d in contact went 7.77 -> 5.79 mm, and on the val split the refiner's C-IoU
  # rose and its MPJPE fell on every set but tracker.
  d_weight: 0.0556
  d_scale: 300.0

evaluation:
  # Object points at which noisy and denoised fields are compared (the inference size).
  num_points: 2000
  # A clean point is in contact when |d| <= this (the paper's C-IoU: 2 mm).
  contact_distance: 0.002
  # A denoised point has a correspondence when its probability exceeds this.
  threshold: 0.5

# The hand model the fields are computed on (--hand overrides it); it must be the one the data
# was synthesised with. Empty: the embedded hand. The weights record it and serve only that
# model (docs/HAND_MODEL.md); left hands are mirrored onto it.
hand:
  model: ""
