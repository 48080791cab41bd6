# Training the offline (bidirectional) TOCH denoiser: `toch train --config
# configs/train_offline.yaml [--resume CKPT | --init WEIGHTS]` (--init fine-tunes: it starts
# from the weights' parameters with a fresh optimiser and step count), and
# `toch train --config configs/train_offline.yaml --evaluate WEIGHTS` to evaluate weights on the
# val and test splits only. These are the settings of the shipped model. Every key is optional:
# an absent key takes the built-in default of its options struct
# (filter/include/toch/filter/training.h, network.h, field_dataset.h). Units are metres.

# The output folder of `toch synth` (objects/, <split>/<set>/*.tochrec, manifest.json).
data_dir: data/synth
# Split folders under data_dir.
train_split: train
val_split: val
test_split: test
# The noise sets trained and validated on, pooled (the authors train on balanced noise, B).
noise_sets: [B]
# Noise sets evaluated on the val and test splits at the end, each on its own (default:
# noise_sets).
eval_noise_sets: [B, T0.01, R-low]
# Read at most this many recordings per split and set (0: all), for smoke runs.
max_sequences: 0
# Where the weights (weights.pt), the checkpoint (checkpoint.pt) and model_card.md go.
out_dir: models/offline
# Optimiser steps in all (a resumed run continues up to this count): one cosine cycle.
steps: 4000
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
  variant: offline
  # Per-point widths: a quarter of the authors' (32, 64, 128, 256 / 128, 64, 32 / 32), as the
  # streaming model's (configs/train.yaml): as close to the clean field as the half-width model
  # in half the training time, which buys more steps.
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
  # learned blend picks the residual's base between the input and its trace (network.h). 0.8
  # weighs the last ~5 frames (1/(1-0.8)). 0 is no trace.
  trace_decay: 0.8
  # Per-frame sizes, the authors' (cheap: they run once per frame).
  encoder_gru_hidden: 256
  latent_dim: 64
  decoder_gru_hidden: 128
  # Object points the encoder reads per frame (the authors': 2000). 256 keeps a network step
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
  # Window length and stride, frames (the authors': 30 and 15).
  window: 30
  stride: 15

optimizer:
  # Adam (the authors': 8e-4 and 1e-6).
  learning_rate: 8.0e-4
  weight_decay: 1.0e-6
  # Cosine annealing with warm restarts: the first cycle's length in steps, the factor by which
  # each cycle grows, and the learning rate at the end of a cycle.
  restart_period: 4000
  restart_multiplier: 2
  min_learning_rate: 1.0e-6

batch:
  # Windows per batch (the authors': 32); every pointwise layer runs on batch x window frames.
  batch_size: 4
  # A random global rotation per window (the field is invariant to it).
  random_rotation: true
  # Time reversal: 0.5 for the offline model (the authors'); must be 0 for a streaming model.
  time_reversal_probability: 0.5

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
  d_weight: 50.0
  d_scale: 10.0

evaluation:
  # Object points at which noisy and denoised fields are compared (the inference size).
  num_points: 2000
  # A clean point is in contact when |d| <= this (the paper's C-IoU: 2 mm).
  contact_distance: 0.002
  # A denoised point has a correspondence when its probability exceeds this.
  threshold: 0.5
