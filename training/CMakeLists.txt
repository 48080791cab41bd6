# The training of the denoiser from `toch synth` recordings (`toch train`, configs/train.yaml):
# the fields of a split's noise sets with the train split's noise scale and the input smoothing,
# the training run with its validations and checkpoints, and the model card.
toch_add_library(training
  SOURCES
    src/recording_fields.cc
    src/training_run.cc
  PUBLIC_DEPS
    toch::core
    toch::filter
  PRIVATE_DEPS
    toch::replay
    toch::service
)
