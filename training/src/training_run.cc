#include "toch/training/training_run.h"

#include <chrono>
#include <iomanip>
#include <sstream>
#include <stdexcept>

#include "toch/training/recording_fields.h"

namespace toch::training {

namespace fs = std::filesystem;

Status TrainingRunOptions::Validate() const {
  if (steps < 0) return ViolatedConstraint("TrainingRunOptions::steps", steps, ">= 0");
  if (val_interval <= 0) {
    return ViolatedConstraint("TrainingRunOptions::val_interval", val_interval, "> 0");
  }
  if (val_batches < 0) {
    return ViolatedConstraint("TrainingRunOptions::val_batches", val_batches, ">= 0");
  }
  if (checkpoint_interval <= 0) {
    return ViolatedConstraint("TrainingRunOptions::checkpoint_interval", checkpoint_interval,
                              "> 0");
  }
  return Status::Ok();
}

TrainingRunResult RunTraining(filter::Trainer& trainer, const filter::FieldDataset& train,
                              const filter::FieldDataset& val, const TrainingRunOptions& options,
                              std::uint64_t val_seed, const StepProgress& progress) {
  if (Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  if (train.num_windows() == 0) {
    throw std::invalid_argument(
        "no training windows: every train sequence is shorter than a window, or its hand stays "
        "beyond the data's max_wrist_distance of the object");
  }
  fs::create_directories(options.out_dir);
  const fs::path weights = options.out_dir / "weights.pt";
  const fs::path checkpoint = options.out_dir / "checkpoint.pt";
  TrainingRunResult result;
  result.first_step = trainer.step();
  const auto start = std::chrono::steady_clock::now();
  double smoothed = 0.0;
  while (trainer.step() < options.steps) {
    const filter::StepStats stats = trainer.Step(train);
    smoothed = trainer.step() == result.first_step + 1 ? stats.loss.total
                                                       : 0.98 * smoothed + 0.02 * stats.loss.total;
    std::ostringstream note;
    note << std::setprecision(4) << "loss " << smoothed << " lr " << stats.learning_rate;
    const bool last = trainer.step() == options.steps;
    if (trainer.step() % options.val_interval == 0 || last) {
      ValidationRow row{trainer.step(), smoothed,
                        trainer.Validate(val, options.val_batches, val_seed)};
      note << " val " << row.val.total;
      result.validations.push_back(row);
    }
    // The last step's save is the one after the loop.
    if (trainer.step() % options.checkpoint_interval == 0 && !last) {
      trainer.SaveCheckpoint(checkpoint);
      trainer.SaveWeights(weights);
    }
    if (progress) progress(trainer.step(), note.str());
  }
  trainer.SaveWeights(weights);
  trainer.SaveCheckpoint(checkpoint);
  result.last_step = trainer.step();
  result.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

std::string DescribeNoiseScale(double min_scale, double max_scale) {
  std::ostringstream out;
  if (min_scale < max_scale)
    out << min_scale << " to " << max_scale << ", drawn per recording";
  else
    out << max_scale;
  return out.str();
}

std::string DescribeSmoothing(const std::map<std::string, filter::OneEuroOptions>& smoothing) {
  if (smoothing.empty()) return "none";
  std::ostringstream out;
  for (const auto& [set, o] : smoothing) {
    if (out.tellp() > 0) out << "; ";
    out << set << ": " << o.min_cutoff_hz << " Hz, beta " << o.beta;
    if (o.articulation_min_cutoff_hz > 0)
      out << ", fingers " << o.articulation_min_cutoff_hz << " Hz";
    out << ", speed cut-off " << o.derivative_cutoff_hz << " Hz";
  }
  return out.str();
}

std::string ModelCard(const ModelCardFacts& f, const TrainingRunResult& run) {
  const filter::NetworkOptions& network = f.train.network;
  const std::int64_t steps = run.last_step - run.first_step;
  std::ostringstream card;
  card << "# TOCH denoiser: " << filter::NetworkVariantName(network.variant) << "\n\n"
       << "- Date: " << f.date << "\n"
       << "- Data: `" << f.data_dir << "`, trained on `" << f.train_split << "/"
       << JoinSets(f.noise_sets) << "` (" << f.train_frames << " frames kept of "
       << f.train_frames_seen << ", " << f.train_windows << " windows, " << f.train_objects
       << " objects), validated on `" << f.val_split << "/" << JoinSets(f.noise_sets) << "`\n"
       << "- Input smoothing (One Euro on the noisy hand in the object's frame, as the refiner's "
          "`smoothing`): "
       << f.input_smoothing << "\n"
       << "- Noise scale on `" << f.train_split << "`: " << f.noise_scale << "\n"
       << "- Seed: " << f.seed << " (parameters and batches), object samples seed " << f.sample_seed
       << "\n"
       << "- Start: " << f.start << "\n"
       << "- Hand model: "
       << (network.hand_fingerprint.empty()
               ? std::string("the embedded default hand")
               : "`" + network.hand_fingerprint + "` (" + f.hand_model +
                     "; the weights belong with that model)")
       << "\n"
       << "- Parameters: " << f.num_parameters << "\n"
       << "- Steps: " << run.last_step << " (this run: " << steps << ", " << std::fixed
       << std::setprecision(1) << run.wall_s << " s wall, " << std::setprecision(3)
       << (steps > 0 ? run.wall_s / steps : 0) << " s per step, " << f.train.num_threads
       << " threads)\n"
       << "- Weights: `weights.pt` (network options as JSON inside: "
       << "`" << network.ToJson() << "`)\n\n"
       << "## Validation loss\n\n| step | train loss (smoothed) | val loss | val BCE | val y MSE | "
          "val d term |\n|---|---|---|---|---|---|\n";
  card << std::defaultfloat << std::setprecision(6);
  for (const ValidationRow& row : run.validations) {
    card << "| " << row.step << " | " << row.train_loss << " | " << row.val.total << " | "
         << row.val.bce << " | " << row.val.y << " | " << row.val.d << " |\n";
  }
  card << "\n## Evaluation (noisy input vs denoised, against the clean field)\n\n";
  for (const filter::EvaluationReport& r : f.evaluations) card << r.ToMarkdown() << "\n";
  card << "## Config (`" << f.config_path << "`)\n\n```yaml\n" << f.config_text << "```\n";
  return card.str();
}

}  // namespace toch::training
