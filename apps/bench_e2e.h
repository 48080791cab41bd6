#pragma once

/// `toch bench --mode e2e`: the product's latency as a tracker attached over ZeroMQ meets it.
///
/// For each load (eval/wire_load.h) it starts `toch refine` (the shipped config, or `config`) and
/// a separate `toch replay` process that plays the load on its drift-free schedule, both children
/// of this executable on loopback ports, and receives the refined frames itself. It runs the
/// refiner and the One Euro baseline behind the same transport (`toch refine --method
/// one_euro`), at 30, 60 and 120 Hz on one stream and at 30 Hz on four, then the highest rate of
/// one stream that the refiner sustains (queue `all`), and times the offline refiner on the same
/// sequence in-process. The report goes to `out` (e2e.md, e2e.json, e2e_latency.png) and to the
/// standard output (eval/e2e_report.h).

#include <cstdint>
#include <string>

#include "hand_options.h"

namespace toch::app {

struct E2eArgs {
  std::string config = "configs/live.yaml";
  std::string offline_config = "configs/offline.yaml";
  std::string out = "bench_out";
  /// Seconds of each load.
  double duration_s = 10.0;
  std::uint64_t seed = 1;
  /// A short run for tests: 2 s loads, one rate of each method, one step of the rate ladder.
  bool quick = false;
  HandPaths hand;
};

void RunE2eBench(const E2eArgs& args);

}  // namespace toch::app
