#pragma once

/// The per-stage latencies of the frames answered in one stats interval, as the `stats`
/// message's percentiles.
///
/// Samples are nanoseconds. The percentile `q` of `n` samples is the nearest rank below,
/// `sorted[floor(q · (n − 1))]`, as everywhere in the product (filter/latency.h): every reported
/// figure is a latency that some frame had. Not synchronised: its owner guards it.

#include <cstdint>
#include <vector>

#include "toch/transports/messages.h"

namespace toch::service {

class LatencyWindow {
 public:
  void Add(const transports::StageLatenciesNs& latency);
  /// The percentiles of every stage since the last call (zeros for an empty window), and a new
  /// window.
  transports::StageLatencyPercentiles TakePercentiles();

 private:
  std::vector<std::int64_t> decode_, queue_, field_, network_, fit_, total_;
};

}  // namespace toch::service
