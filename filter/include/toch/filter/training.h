#pragma once

/// Training and evaluation of the TOCH denoiser (network.h) on a `FieldDataset`.
///
/// The loss is the authors' form of the paper's Eq. 3–4, over the valid queries of a batch:
///
///   L = BCE(ĉ, c; positive weight 6) + 20 · MSE(ŷ, y) + 5 · Σ w·(10·d̂ − 10·d)² / Σ c,
///
/// the `y` and `d` terms over the queries whose target has `c = 1` only. The weights are, per
/// frame, a softmax of `−|10·d|` over the frame's targets in correspondence, times their count
/// `N_i` (so that every point of the batch weighs the same on average, whatever its frame):
///
///   w_j = N_i · exp(−|10·d_j|) / Σ_k exp(−|10·d_k|).
///
/// The optimiser is Adam with weight decay and a cosine schedule with warm restarts.

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "toch/filter/field_dataset.h"
#include "toch/filter/network.h"

namespace toch::filter {

struct LossOptions {
  /// Positive-class weight of the BCE on `c` (the authors': 6).
  double positive_weight = 6.0;
  /// Weight of the MSE on `y` (the authors': 20).
  double y_weight = 20.0;
  /// Weight of the weighted MSE on `d_scale · d` (the authors': 5).
  double d_weight = 5.0;
  /// Scale of `d` in its loss term and its softmax weights (the authors': 10).
  double d_scale = 10.0;

  /// Each is finite and positive.
  Status Validate() const;
};

/// The terms of the loss on one batch.
struct LossTerms {
  double total = 0.0;
  double bce = 0.0;
  double y = 0.0;
  double d = 0.0;
};

/// The weights `w` of Eq. 4 for one frame: `d` the target distances (metres) and `c` the target
/// flags of its points. Zero where `c = 0`. Computed by the same code as the training loss.
std::vector<float> DistanceWeights(const std::vector<float>& d, const std::vector<float>& c,
                                   double d_scale = LossOptions{}.d_scale);

struct TrainOptions {
  NetworkOptions network;
  LossOptions loss;
  BatchOptions batch;
  /// Adam's learning rate at the start of each cosine cycle (the authors': 8e-4).
  double learning_rate = 8e-4;
  /// Adam's (L2) weight decay (the authors': 1e-6).
  double weight_decay = 1e-6;
  /// Length of the first cosine cycle, steps.
  int restart_period = 2000;
  /// Each cycle is this many times longer than the one before.
  int restart_multiplier = 2;
  /// The learning rate at the end of each cycle.
  double min_learning_rate = 1e-6;
  /// Seed of the parameters' initialisation (`torch::manual_seed`) and of the batches.
  uint64_t seed = 0;
  /// Torch's intra-op threads (a process-wide setting); 0 leaves it as it is.
  int num_threads = 2;

  /// Validates every nested options struct and the rules between them (time reversal is for the
  /// offline model only).
  Status Validate() const;
};

/// One optimiser step's outcome.
struct StepStats {
  LossTerms loss;
  double learning_rate = 0.0;
};

class Trainer {
 public:
  /// Initialises the network from `options.seed`. Throws `std::invalid_argument` for invalid
  /// options.
  explicit Trainer(const TrainOptions& options);
  ~Trainer();
  Trainer(Trainer&&) noexcept;
  Trainer& operator=(Trainer&&) noexcept;

  /// One optimiser step on a batch drawn from `data`.
  StepStats Step(const FieldDataset& data);
  /// One optimiser step on a given batch. Throws `std::invalid_argument` naming the first array
  /// whose size does not match the batch's shape (here and in `Loss`).
  StepStats Step(const FieldBatch& batch);
  /// The loss on `batch`, without gradients.
  LossTerms Loss(const FieldBatch& batch) const;
  /// The mean loss over `num_batches` batches drawn from `data` with a fixed `seed` (the same
  /// batches on every call), without augmentation.
  LossTerms Validate(const FieldDataset& data, int num_batches, uint64_t seed) const;

  /// Steps taken, including those of a resumed checkpoint.
  int64_t step() const;
  int64_t num_parameters() const;
  const TrainOptions& options() const;

  /// Writes the weights file that the denoisers load (options and parameters).
  void SaveWeights(const std::filesystem::path& path) const;
  /// Writes a checkpoint: weights, optimiser state, step and the batch generator's state.
  void SaveCheckpoint(const std::filesystem::path& path) const;
  /// Resumes from a checkpoint written with the same network options. Throws
  /// `std::runtime_error` for a missing, malformed or mismatched file.
  void LoadCheckpoint(const std::filesystem::path& path);
  /// Starts from the parameters of a weights file written with the same network options (a
  /// fine-tune): the optimiser's state and the step count stay fresh. Throws
  /// `std::runtime_error` for a missing, malformed or mismatched file.
  void LoadWeights(const std::filesystem::path& path);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Agreement of one field with the clean field, over a set of frames.
struct FieldErrors {
  /// Of the points with `c = 1` in the field, the fraction with `c = 1` in the clean field.
  double precision = 0.0;
  /// Of the points with `c = 1` in the clean field, the fraction found.
  double recall = 0.0;
  double f1 = 0.0;
  /// Mean |d − d_clean| over the points with `c = 1` in both, mm.
  double d_error_mm = 0.0;
  /// The same over the points in contact in the clean field (`|d_clean| <= contact_distance`),
  /// mm.
  double d_contact_error_mm = 0.0;
  /// Mean ‖y − y_clean‖ over the points with `c = 1` in both, mm.
  double y_error_mm = 0.0;
  /// The field's own C-IoU: per frame, the IoU of the points in contact (`c = 1` and
  /// `|d| <= contact_distance`) in the field and in the clean field, averaged over the frames
  /// where either has contact, percent. The refiner's C-IoU (`toch eval`) is that of the fitted
  /// hand's field; this one says how much of it the network alone gets right.
  double contact_iou_pct = 0.0;
};

struct EvaluationOptions {
  /// Points per object at which the fields are compared (the inference size).
  int num_points = 2000;
  /// A clean point is in contact when `|d| <= contact_distance`, metres (the paper's C-IoU: 2 mm).
  double contact_distance = 0.002;
  /// Threshold on the denoised `c_prob`.
  float threshold = 0.5f;

  Status Validate() const;
};

/// The noisy input against the denoised output, both measured against the clean field.
struct EvaluationReport {
  std::string split;
  int num_runs = 0;
  int num_frames = 0;
  FieldErrors noisy;
  FieldErrors denoised;
  /// Mean time of the network per frame, ms.
  double network_ms_per_frame = 0.0;

  /// A Markdown table of both rows.
  std::string ToMarkdown() const;
};

/// Runs the model in `weights` over every run of `data` (a streaming model step by step from a
/// reset at each run's start; an offline model in consecutive windows of `data`'s window length)
/// and compares. Throws `std::runtime_error` for a bad weights file.
EvaluationReport Evaluate(const std::filesystem::path& weights, const FieldDataset& data,
                          const std::string& split, const EvaluationOptions& options = {});

}  // namespace toch::filter
