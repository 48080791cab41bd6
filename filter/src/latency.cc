#include "toch/filter/latency.h"

#include <algorithm>
#include <numeric>

namespace toch::filter {

LatencySummary SummariseLatency(std::vector<std::int64_t> samples_ns) {
  LatencySummary s;
  s.count = samples_ns.size();
  if (samples_ns.empty()) return s;
  std::sort(samples_ns.begin(), samples_ns.end());
  const auto ms = [](std::int64_t ns) { return 1e-6 * static_cast<double>(ns); };
  const auto at = [&](double q) { return ms(PercentileOfSorted(samples_ns, q)); };
  s.p50_ms = at(0.5);
  s.p90_ms = at(0.9);
  s.p99_ms = at(0.99);
  s.max_ms = ms(samples_ns.back());
  s.mean_ms = 1e-6 * std::accumulate(samples_ns.begin(), samples_ns.end(), 0.0) /
              static_cast<double>(samples_ns.size());
  return s;
}

void StageLatencies::Add(const StageTimes& times) {
  field_ns_.push_back(times.field_ns);
  total_ns_.push_back(times.total_ns);
  if (times.network_ns > 0) network_ns_.push_back(times.network_ns);
  if (times.fit_ns > 0) fit_ns_.push_back(times.fit_ns);
  if (times.observation_ns > 0) observation_ns_.push_back(times.observation_ns);
}

std::vector<StageLatencies::Stage> StageLatencies::stages() const {
  std::vector<Stage> out;
  if (!observation_ns_.empty()) out.push_back({"keypoints", &observation_ns_});
  for (const Stage& stage : {Stage{"field", &field_ns_}, Stage{"network", &network_ns_},
                             Stage{"fit", &fit_ns_}, Stage{"total", &total_ns_}}) {
    out.push_back(stage);
  }
  return out;
}

}  // namespace toch::filter
