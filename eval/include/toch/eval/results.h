#pragma once

/// What `toch eval` measures (docs/EVAL.md): the metrics of every method on every noise set,
/// pooled over its sequences, with the protocol that produced them. `Evaluator` (evaluator.h)
/// fills an `EvalReport`; report.h writes it as markdown and JSON, plots.h draws it, targets.h
/// checks it.
///
/// Metric means pool frames over sequences (`replay::MetricMean`): a long sequence weighs more
/// than a short one. Units are the metrics' own (mm, cm³, %, mm/frame²); times are seconds.

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "toch/eval/one_euro_tuning.h"
#include "toch/filter/refiner.h"
#include "toch/replay/evaluation.h"

namespace toch::eval {

/// The methods, in report order.
const std::vector<std::string>& EvalMethods();

enum class EvalMetric { kMpjpe, kMpvpe, kIv, kCiou, kPen, kAccel };

struct EvalMetricInfo {
  EvalMetric metric;
  /// The JSON key ("mpjpe_mm").
  const char* key;
  /// Its name in text ("MPJPE") and its unit ("mm").
  const char* name;
  const char* unit;
  /// A column header with its unit ("MPJPE mm").
  const char* label;
  /// An axis label in ASCII ("MPJPE (mm)").
  const char* axis;
};

/// The six metrics in report order.
const std::vector<EvalMetricInfo>& EvalMetrics();

/// The metric whose JSON key is `key` ("iv_cm3"), or `std::nullopt`.
std::optional<EvalMetric> MetricByKey(const std::string& key);

/// The description of `metric`.
const EvalMetricInfo& MetricInfo(EvalMetric metric);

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
  /// Frames by status, for the refiner (`refined`, `passthrough`, `degraded (...)`).
  std::map<std::string, std::int64_t> statuses;
  /// Frames whose fit ran, those of them whose fit hit its budget (work, iteration cap or CPU
  /// time; fitter.h), and of those the ones that the CPU-time guard ended, for the refiner.
  std::int64_t fits = 0;
  std::int64_t fit_budget_hits = 0;
  std::int64_t fit_cpu_guard_hits = 0;
  /// The sum over those fits of the denoised field's share in the field fitted
  /// (`RefinedFrame::network_share`).
  double network_share_sum = 0.0;
  /// The refined frames whose correction the bound scaled back (`RefinedFrame::correction_scale`
  /// below 1; correction_bound.h).
  std::int64_t bounded = 0;

  /// How much the learned prior counted: the share's mean over the fits; none without fits.
  std::optional<double> network_share_mean() const {
    if (fits == 0) return std::nullopt;
    return network_share_sum / static_cast<double>(fits);
  }
};

/// The jitter of one noisy sequence, over all its frames.
struct InputJitter {
  /// Of its parameters (filter/jitter_estimator.h).
  filter::JitterEstimate params;
  /// Of its 21 keypoints, metres per frame and coordinate, by the same estimator
  /// (`filter::SigmaFromSecondDifferences` over every coordinate and frame).
  double keypoints_m = 0.0;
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

/// How the evaluation was run, for the report.
struct EvalProtocol {
  std::string data;
  std::string split;
  int max_sequences = 0;
  std::string config;
  replay::SequenceScoreOptions score;
  OneEuroGrid one_euro_grid;
  /// `one_euro_adaptive`'s reference noises.
  filter::OneEuroOptions::NoiseAdaptation one_euro_adaptation;
  /// `one_euro`'s choice for each set, on that set's validation recordings.
  std::map<std::string, OneEuroChoice> one_euro;
  /// `one_euro_pooled`'s one choice, on every set's validation recordings together.
  OneEuroChoice one_euro_pooled;
  /// `one_euro_adaptive`'s one choice, on every set's validation recordings together, with the
  /// cut-offs adapting to each stream's jitter.
  OneEuroChoice one_euro_adaptive;
  /// The refiner's config file that `stream` and `fit_only` run (configs/live.yaml).
  std::string stream_config;
  /// Its options, the same on every set.
  filter::RefinerOptions stream;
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
  /// `input_jitter[set]`: the jitter of each scored sequence's noisy hand (world frame), over
  /// the whole sequence: what the refiner's smoothing and fusion see.
  std::map<std::string, std::vector<InputJitter>> input_jitter;
  /// The streaming weights' path.
  std::string model;
  EvalProtocol protocol;
};

}  // namespace toch::eval
