#pragma once

/// Latency percentiles of the refiner's stages (`StageTimes`, refiner.h), as the product reports
/// them (`toch bench`, `toch demo`).
///
/// Samples are nanoseconds; summaries are milliseconds. The percentile `q` of `n` samples is the
/// nearest rank below, `sorted[floor(q · (n − 1))]`: p50 of two samples is the smaller one, and
/// every reported percentile is a latency that some frame had.

#include <array>
#include <cstdint>
#include <vector>

#include "toch/filter/refiner.h"

namespace toch::filter {

struct LatencySummary {
  double p50_ms = 0.0;
  double p90_ms = 0.0;
  double p99_ms = 0.0;
  double max_ms = 0.0;
  double mean_ms = 0.0;
  /// Samples summarised; every other field is 0 when there are none.
  std::size_t count = 0;
};

/// The percentile `q` (in [0, 1]) of `sorted` (ascending) by the rule above, nearest rank below;
/// 0 for no samples.
template <typename T>
T PercentileOfSorted(const std::vector<T>& sorted, double q) {
  if (sorted.empty()) return T{0};
  return sorted[static_cast<std::size_t>(q * static_cast<double>(sorted.size() - 1))];
}

/// The percentiles, maximum and mean of `samples_ns`.
LatencySummary SummariseLatency(std::vector<std::int64_t> samples_ns);

/// The latencies of a run of frames, per stage. A stage that did not run on a frame (a zero time:
/// the fit of a passthrough frame) adds no sample, so its percentiles are over the frames it ran
/// on; the field and the total add one for every frame.
class StageLatencies {
 public:
  void Add(const StageTimes& times);

  struct Stage {
    const char* name;
    const std::vector<std::int64_t>* samples_ns;
  };
  /// "keypoints" (the fit of hands given as keypoints or vertices; only when some frame had
  /// one), then "field", "network", "fit" and "total", in that order: total is last.
  std::vector<Stage> stages() const;

 private:
  std::vector<std::int64_t> observation_ns_, field_ns_, network_ns_, fit_ns_, total_ns_;
};

}  // namespace toch::filter
