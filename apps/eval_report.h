#pragma once

/// The results of `toch eval` and their outputs: the metrics of every method on every noise set,
/// the quality targets (docs/EVAL.md) checked against them, the markdown report and the JSON.
///
/// JSON (`ToJson`):
///
///   {"sets": {SET: {METHOD: {"mpjpe_mm", "mpvpe_mm", "iv_cm3", "ciou_pct", "pen_mm",
///                            "accel_mm"}}},
///    "data_seed": <the dataset's seed, or null>, "model": <the streaming weights' path>,
///    "targets": [...], "protocol": {...}, "timing": {...}}
///
/// A metric without a defined value (no frame counted) is `null`; a method that could not run has
/// every metric `null` and a `"missing"` string that says why.

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "toch/filter/one_euro.h"
#include "toch/replay/evaluation.h"

namespace toch::app {

/// The methods, in report order.
inline const std::vector<std::string>& EvalMethods() {
  static const std::vector<std::string> kMethods = {"raw", "one_euro", "stream", "offline"};
  return kMethods;
}

enum class EvalMetric { kMpjpe, kMpvpe, kIv, kCiou, kPen, kAccel };

struct EvalMetricInfo {
  EvalMetric metric;
  /// The JSON key ("mpjpe_mm").
  const char* key;
  /// A column header with its unit ("MPJPE mm").
  const char* label;
  /// An axis label in ASCII ("MPJPE (mm)").
  const char* axis;
};

/// The six metrics in report order.
const std::vector<EvalMetricInfo>& EvalMetrics();

/// The value of `metric` in `scores`, `std::nullopt` when no frame was counted.
std::optional<double> MetricValue(const replay::SequenceScores& scores, EvalMetric metric);

/// One method on one noise set, pooled over its sequences.
struct MethodResult {
  /// Empty when the method ran; otherwise why it could not.
  std::string missing;
  replay::SequenceScores scores;
  int sequences = 0;
  std::int64_t frames = 0;
  /// Wall time of the method itself over every sequence (the scoring excluded), seconds.
  double run_s = 0.0;
  /// Wall time of scoring its output, seconds.
  double score_s = 0.0;
  /// Frames by status, for the refiner (`refined`, `passthrough`, `degraded`).
  std::map<std::string, std::int64_t> statuses;
};

/// One sequence's scores, for the per-sequence plots.
struct SequenceRow {
  std::string set;
  /// The recording's file stem.
  std::string name;
  /// By method; a missing method has no entry.
  std::map<std::string, replay::SequenceScores> methods;
};

/// A frame to draw the contact maps of: the object's samples and each map on them.
struct ContactShowcase {
  std::string set;
  std::string sequence;
  int frame = 0;
  /// `N x 3` object samples, object frame, metres, and their unit outward normals.
  Points3f points;
  Points3f normals;
  std::vector<uint8_t> clean;
  /// By method.
  std::map<std::string, std::vector<uint8_t>> methods;
};

/// The One Euro filter's parameters chosen for a set.
struct OneEuroChoice {
  /// The chosen filter: a point of the grid, or the filter's defaults when untuned.
  filter::OneEuroOptions options;
  /// The validation MPJPE of the choice, mm; `std::nullopt` when untuned.
  std::optional<double> val_mpjpe_mm;
  /// Where the choice comes from ("val/T0.01, 10 sequences" or why untuned).
  std::string source;
};

/// How the evaluation was run, for the report.
struct EvalProtocol {
  std::string data;
  std::string split;
  int max_sequences = 0;
  std::string config;
  replay::SequenceScoreOptions score;
  std::vector<double> one_euro_min_cutoffs_hz;
  std::vector<double> one_euro_betas;
  std::vector<double> one_euro_articulation_min_cutoffs_hz;
  double one_euro_derivative_cutoff_hz = 1.0;
  bool one_euro_per_set = true;
  /// Whether `stream`'s smoothing in the object's frame took each set's One Euro choice.
  bool one_euro_shared_with_stream = false;
  /// The refiner's `smoothing.contact_cutoff_scale`: `stream`'s cut-offs are multiplied by it
  /// while the network reports contact.
  double stream_contact_cutoff_scale = 1.0;
  std::map<std::string, OneEuroChoice> one_euro;
  std::string offline_model;
};

struct EvalReport {
  /// Noise sets in report order.
  std::vector<std::string> sets;
  /// `results[set][method]`, every method of `EvalMethods()` present.
  std::map<std::string, std::map<std::string, MethodResult>> results;
  std::vector<SequenceRow> sequences;
  std::vector<ContactShowcase> showcases;
  std::optional<std::uint64_t> data_seed;
  /// The streaming weights' path.
  std::string model;
  EvalProtocol protocol;
};

/// One of the quality targets (docs/EVAL.md), checked on the measurement.
struct TargetResult {
  /// What is required, in words ("T0.01 MPJPE -38% or better").
  std::string target;
  std::string set;
  /// The metric's JSON key.
  std::string metric;
  /// The quantity compared: "change vs raw (%)", "ratio vs raw", "value (mm)", ...
  std::string quantity;
  /// `measured <op> threshold` must hold; `op` is one of "<=", "<", ">=", ">".
  std::string op;
  double threshold = 0.0;
  /// The measured quantity; `std::nullopt` when it cannot be computed (`note` says why).
  std::optional<double> measured;
  /// Whether the target is met; `std::nullopt` when it cannot be decided.
  std::optional<bool> met;
  /// How far the measurement is from the threshold, in the quantity's unit (0 when met).
  std::optional<double> miss;
  std::string note;
};

/// Checks every quality target whose set was evaluated.
std::vector<TargetResult> EvaluateTargets(const EvalReport& report);

std::string ToMarkdown(const EvalReport& report, const std::vector<TargetResult>& targets);
nlohmann::json ToJson(const EvalReport& report, const std::vector<TargetResult>& targets);

}  // namespace toch::app
