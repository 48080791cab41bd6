#pragma once

/// The report of `toch bench --mode e2e`: each run's load and latency (wire_load.h), the service
/// process's CPU and memory, the refiner beside the One Euro baseline behind the same transport,
/// the highest sustained rate and the offline mode's cost, as a markdown table, a JSON file and a
/// picture of the latency distributions.
///
/// The JSON has the shape `{"stages": {STAGE: {"p50_ms", "p99_ms"}}, "e2e": {RATE: {"p50_ms",
/// "p99_ms", "p999_ms", "drops", ...}}, "max_fps", "streams4_30hz": {"p99_ms", "drops", ...},
/// "one_euro_e2e_p50_ms", "offline_ms_per_frame", "machine", "runs": [...]}`, where `stages` are
/// the refiner's own stage times at the lowest rate of one stream, `e2e` the refiner's runs of one
/// stream by rate, and `runs` every run in full.

#include <sys/types.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "toch/eval/wire_load.h"

namespace toch::eval {

/// What a process used, from /proc (Linux).
struct ProcessUsage {
  /// User and system CPU time so far, seconds.
  double cpu_s = 0.0;
  /// The peak resident memory so far (VmHWM), MiB.
  double peak_rss_mib = 0.0;
};

/// Throws `std::runtime_error` when the process is gone or /proc cannot be read.
ProcessUsage ReadProcessUsage(pid_t pid);

/// This machine in words: the CPU model, the online cores and the memory.
std::string MachineDescription();

/// One run of a load through one service.
struct E2eRun {
  /// "refiner" or "one_euro".
  std::string method;
  /// "latest" or "all".
  std::string queue;
  LoadPlan plan;
  LoadResult result;
  /// The service's CPU over the load (cores: CPU seconds per second) and its peak memory.
  double cpu_cores = 0.0;
  double peak_rss_mib = 0.0;
};

struct E2eReport {
  std::vector<E2eRun> runs;
  /// The highest rate of one stream that the refiner sustained (queue `all`), frames per second;
  /// 0 when none of the rates tried was.
  double max_fps = 0.0;
  /// The rates tried for it, each with whether it was sustained.
  std::vector<std::pair<double, bool>> max_fps_ladder;
  /// The offline refiner's wall time per frame on the same sequence, milliseconds.
  double offline_ms_per_frame = 0.0;
  std::string machine;
  /// The object's triangles and the samples drawn on it.
  int object_faces = 0;
  int object_points = 0;
  /// The command that reproduces the report.
  std::string command;
};

nlohmann::json ToJson(const E2eReport& report);
std::string ToMarkdown(const E2eReport& report);

/// Writes a PNG of the end-to-end latency's CDF (left) and histogram (right), one curve per run.
/// Throws `std::runtime_error` when the file cannot be written.
void WriteLatencyFigure(const E2eReport& report, const std::filesystem::path& path);

}  // namespace toch::eval
