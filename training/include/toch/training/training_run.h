#pragma once

/// One training run of the denoiser, as `toch train` makes it: the optimiser's steps on the train
/// split, the validation loss every `val_interval` steps, the weights and a checkpoint every
/// `checkpoint_interval` steps and at the end, and the model card that says what was trained,
/// on what, and how well (models/*/model_card.md).
///
/// The run continues a `filter::Trainer` from its current step (0, or that of a resumed
/// checkpoint) up to `steps`. Files: `<out_dir>/weights.pt` (what the denoisers load),
/// `<out_dir>/checkpoint.pt` (what `--resume` reads) and `<out_dir>/model_card.md`.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "toch/core/status.h"
#include "toch/filter/field_dataset.h"
#include "toch/filter/one_euro.h"
#include "toch/filter/training.h"

namespace toch::training {

struct TrainingRunOptions {
  /// Where the weights and the checkpoint are written (created if needed).
  std::filesystem::path out_dir = "models/streaming";
  /// The step the run stops at, counting the steps of a resumed checkpoint.
  std::int64_t steps = 20000;
  /// Steps between two validations (and after the last step).
  std::int64_t val_interval = 500;
  /// Batches of the val split in each validation (the same batches every time).
  int val_batches = 8;
  /// Steps between two saves of the weights and the checkpoint (and after the last step).
  std::int64_t checkpoint_interval = 1000;

  /// `steps >= 0`, `val_batches >= 0`, both intervals > 0.
  Status Validate() const;
};

/// One validation: the step, the train loss smoothed over the steps before it (an exponential
/// mean with weight 0.02 per step, from the run's first step) and the val loss.
struct ValidationRow {
  std::int64_t step = 0;
  double train_loss = 0.0;
  filter::LossTerms val;
};

/// What a run did.
struct TrainingRunResult {
  /// The trainer's step when the run began, and when it ended.
  std::int64_t first_step = 0;
  std::int64_t last_step = 0;
  /// Wall time of the steps, validations and saves, seconds.
  double wall_s = 0.0;
  std::vector<ValidationRow> validations;
};

/// Told after each step: the trainer's step and a note for a progress bar (the smoothed loss,
/// the learning rate, and the val loss on a validation step).
using StepProgress = std::function<void(std::int64_t step, const std::string& note)>;

/// Steps `trainer` on `train` up to `options.steps`, validating on `val` with batches seeded by
/// `val_seed`, and writes the weights and the checkpoint into `out_dir`. Throws
/// `std::invalid_argument` for invalid options or a `train` without windows, and
/// `std::runtime_error` for a failed write.
TrainingRunResult RunTraining(filter::Trainer& trainer, const filter::FieldDataset& train,
                              const filter::FieldDataset& val, const TrainingRunOptions& options,
                              std::uint64_t val_seed, const StepProgress& progress = {});

/// What a model card states besides the run itself: where the weights came from.
struct ModelCardFacts {
  /// When the card is written, as it should read ("2026-12-24 08:00 UTC").
  std::string date;
  /// The dataset root, the splits and the noise sets trained and validated on.
  std::string data_dir;
  std::string train_split;
  std::string val_split;
  std::vector<std::string> noise_sets;
  /// Of the train split's dataset.
  int train_frames = 0;
  int train_frames_seen = 0;
  int train_windows = 0;
  int train_objects = 0;
  /// The input smoothing per set, and the noise scale, as sentences.
  std::string input_smoothing;
  std::string noise_scale;
  /// The seed of the parameters and batches, and of the object samples.
  std::uint64_t seed = 0;
  std::uint64_t sample_seed = 0;
  /// How the parameters began (random, resumed, fine-tuned), as a sentence.
  std::string start;
  /// The hand model's path when it is not the embedded default (empty: the default).
  std::string hand_model;
  /// The trainer's options (the network's, stored in the weights, and the threads).
  filter::TrainOptions train;
  std::int64_t num_parameters = 0;
  /// The field errors of the finished weights, per split and set.
  std::vector<filter::EvaluationReport> evaluations;
  /// The config the run read: its path and its text, quoted whole.
  std::string config_path;
  std::string config_text;
};

/// The model card, Markdown.
std::string ModelCard(const ModelCardFacts& facts, const TrainingRunResult& run);

/// `1.5`, or `0.25 to 1.5, drawn per recording`: a noise scale range as the card states it.
std::string DescribeNoiseScale(double min_scale, double max_scale);

/// `B: 4 Hz, beta 0, speed cut-off 1 Hz; R-high: 16 Hz, beta 0.1, fingers 1 Hz, speed cut-off
/// 1 Hz`, or `none`: the input smoothing per set as the card states it.
std::string DescribeSmoothing(const std::map<std::string, filter::OneEuroOptions>& smoothing);

}  // namespace toch::training
