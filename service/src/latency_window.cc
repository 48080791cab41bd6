#include "toch/service/latency_window.h"

#include <algorithm>

#include "toch/filter/latency.h"

namespace toch::service {
namespace {

transports::LatencyPercentilesNs Take(std::vector<std::int64_t>& samples) {
  transports::LatencyPercentilesNs p;
  if (!samples.empty()) {
    std::sort(samples.begin(), samples.end());
    p = {filter::PercentileOfSorted(samples, 0.5), filter::PercentileOfSorted(samples, 0.9),
         filter::PercentileOfSorted(samples, 0.99), samples.back()};
  }
  samples.clear();
  return p;
}

}  // namespace

void LatencyWindow::Add(const transports::StageLatenciesNs& latency) {
  decode_.push_back(latency.decode_ns);
  queue_.push_back(latency.queue_ns);
  field_.push_back(latency.field_ns);
  network_.push_back(latency.network_ns);
  fit_.push_back(latency.fit_ns);
  total_.push_back(latency.total_ns);
}

transports::StageLatencyPercentiles LatencyWindow::TakePercentiles() {
  transports::StageLatencyPercentiles p;
  p.decode = Take(decode_);
  p.queue = Take(queue_);
  p.field = Take(field_);
  p.network = Take(network_);
  p.fit = Take(fit_);
  p.total = Take(total_);
  return p;
}

}  // namespace toch::service
