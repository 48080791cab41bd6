# A tiny dataset for tests and smoke runs: configs/synth.yaml documents every key.
seed: 7
num_threads: 0
mpjpe_frame_stride: 5
sequence:
  fps: 30
  min_duration_s: 2.0
  max_duration_s: 3.0
splits:
  train:
    num_sequences: 4
    objects_per_family: 1
    families: [sphere, cylinder]
  val:
    num_sequences: 1
    objects_per_family: 1
    families: [bowl]
  test:
    num_sequences: 2
    objects_per_family: 1
    families: [mug, bottle]
user_mesh_split: test
noise:
  sets: [T0.01, T0.02, R-low, R-high, B, tracker]
