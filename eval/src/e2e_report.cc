#include "toch/eval/e2e_report.h"

#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "toch/viz/chart.h"

namespace toch::eval {
namespace {

std::string RunName(const E2eRun& run) {
  char name[96];
  std::snprintf(name, sizeof(name), "%s %g Hz x %d", run.method.c_str(), run.plan.rate_hz,
                run.plan.streams);
  return name;
}

nlohmann::json RunJson(const E2eRun& run) {
  const LoadResult& r = run.result;
  nlohmann::json j = {{"method", run.method},
                      {"queue", run.queue},
                      {"rate_hz", run.plan.rate_hz},
                      {"streams", run.plan.streams},
                      {"duration_s", run.plan.duration_s},
                      {"sent", r.sent},
                      {"answered", r.answered},
                      {"drops", r.drops},
                      {"statuses", r.statuses},
                      {"p50_ms", r.p50_ms},
                      {"p90_ms", r.p90_ms},
                      {"p99_ms", r.p99_ms},
                      {"p999_ms", r.p999_ms},
                      {"max_ms", r.max_ms},
                      {"throughput_fps", r.throughput_fps},
                      {"cpu_cores", run.cpu_cores},
                      {"peak_rss_mib", run.peak_rss_mib}};
  for (const auto& [stage, p] : r.service_ms) {
    j["service_stages"][stage] = {{"p50_ms", p.first}, {"p99_ms", p.second}};
  }
  return j;
}

const E2eRun* Find(const E2eReport& report, const std::string& method, double rate, int streams) {
  for (const E2eRun& run : report.runs) {
    if (run.method == method && run.plan.rate_hz == rate && run.plan.streams == streams) {
      return &run;
    }
  }
  return nullptr;
}

std::string Rate(double hz) {
  char text[32];
  std::snprintf(text, sizeof(text), "%g", hz);
  return text;
}

}  // namespace

ProcessUsage ReadProcessUsage(pid_t pid) {
  const std::string dir = "/proc/" + std::to_string(pid);
  std::ifstream stat(dir + "/stat");
  std::string line;
  if (!std::getline(stat, line)) {
    throw std::runtime_error("cannot read " + dir + "/stat: the process is gone");
  }
  // Fields after the command name (which may hold spaces, inside parentheses): utime and stime
  // are the 14th and 15th fields of the line.
  std::istringstream rest(line.substr(line.rfind(')') + 2));
  std::string field;
  double utime = 0.0, stime = 0.0;
  for (int i = 3; i <= 15 && rest >> field; ++i) {
    if (i == 14) utime = std::stod(field);
    if (i == 15) stime = std::stod(field);
  }
  ProcessUsage usage;
  usage.cpu_s = (utime + stime) / static_cast<double>(sysconf(_SC_CLK_TCK));
  std::ifstream status(dir + "/status");
  while (std::getline(status, line)) {
    if (line.rfind("VmHWM:", 0) == 0) usage.peak_rss_mib = std::stod(line.substr(6)) / 1024.0;
  }
  return usage;
}

std::string MachineDescription() {
  std::ifstream cpuinfo("/proc/cpuinfo");
  std::string line, model = "unknown CPU";
  while (std::getline(cpuinfo, line)) {
    if (line.rfind("model name", 0) == 0) {
      model = line.substr(line.find(':') + 2);
      break;
    }
  }
  const long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGE_SIZE);
  char text[256];
  std::snprintf(text, sizeof(text), "%s, %u cores, %.0f GiB", model.c_str(),
                std::thread::hardware_concurrency(),
                static_cast<double>(pages) * static_cast<double>(page) / (1 << 30));
  return text;
}

nlohmann::json ToJson(const E2eReport& report) {
  nlohmann::json j;
  j["machine"] = report.machine;
  j["command"] = report.command;
  j["object_faces"] = report.object_faces;
  j["object_points"] = report.object_points;
  // The refiner's own stages, from its run at the lowest rate of one stream.
  const E2eRun* base = nullptr;
  for (const E2eRun& run : report.runs) {
    if (run.method == "refiner" && run.plan.streams == 1 &&
        (!base || run.plan.rate_hz < base->plan.rate_hz)) {
      base = &run;
    }
  }
  j["stages"] = nlohmann::json::object();
  if (base) {
    for (const auto& [stage, p] : base->result.service_ms) {
      j["stages"][stage == "net" ? "network" : stage] = {{"p50_ms", p.first}, {"p99_ms", p.second}};
    }
  }
  j["e2e"] = nlohmann::json::object();
  for (const E2eRun& run : report.runs) {
    if (run.method == "refiner" && run.plan.streams == 1) {
      j["e2e"][Rate(run.plan.rate_hz)] = RunJson(run);
    }
  }
  if (const E2eRun* four = Find(report, "refiner", 30.0, 4)) j["streams4_30hz"] = RunJson(*four);
  if (const E2eRun* floor = Find(report, "one_euro", 30.0, 1)) {
    j["one_euro_e2e_p50_ms"] = floor->result.p50_ms;
  }
  j["max_fps"] = report.max_fps;
  for (const auto& [rate, sustained] : report.max_fps_ladder) {
    j["max_fps_ladder"].push_back({{"rate_hz", rate}, {"sustained", sustained}});
  }
  j["offline_ms_per_frame"] = report.offline_ms_per_frame;
  for (const E2eRun& run : report.runs) j["runs"].push_back(RunJson(run));
  return j;
}

std::string ToMarkdown(const E2eReport& report) {
  std::ostringstream md;
  char row[512];
  md << "End to end over loopback ZeroMQ: a separate `toch replay` process plays each load into "
        "`toch refine`; a frame's latency runs from its intended send time to the receipt of "
        "its refined frame. Object: "
     << report.object_faces << " triangles, " << report.object_points
     << " points. Machine: " << report.machine << ".\n\n";
  md << "| method | rate | streams | queue | p50 ms | p90 ms | p99 ms | p99.9 ms | max ms | "
        "answered / sent | degraded | fps | CPU cores | peak RSS MiB |\n";
  md << "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const E2eRun& run : report.runs) {
    const LoadResult& r = run.result;
    std::snprintf(row, sizeof(row),
                  "| %s | %g Hz | %d | %s | %.2f | %.2f | %.2f | %.2f | %.2f | %lld / %lld | "
                  "%lld | %.1f | %.2f | %.0f |\n",
                  run.method.c_str(), run.plan.rate_hz, run.plan.streams, run.queue.c_str(),
                  r.p50_ms, r.p90_ms, r.p99_ms, r.p999_ms, r.max_ms,
                  static_cast<long long>(r.answered), static_cast<long long>(r.sent),
                  static_cast<long long>(r.degraded()), r.throughput_fps, run.cpu_cores,
                  run.peak_rss_mib);
    md << row;
  }
  const E2eRun* refiner = Find(report, "refiner", 30.0, 1);
  const E2eRun* floor = Find(report, "one_euro", 30.0, 1);
  md << "\nDegraded: answers whose fit fell short, the fit's best point after its budget ran out "
        "or the tracker's hand after it diverged (JSON: each run's `statuses`).\n";
  if (refiner && floor && floor->result.p50_ms > 0.0) {
    std::snprintf(row, sizeof(row),
                  "At 30 Hz, the refiner's p50 is %.1fx the One Euro baseline's (%.2f against "
                  "%.2f ms: the transport and the codec alone).\n",
                  refiner->result.p50_ms / floor->result.p50_ms, refiner->result.p50_ms,
                  floor->result.p50_ms);
    md << row;
  }
  std::snprintf(row, sizeof(row),
                "Highest sustained rate of one stream (queue all): %.0f frames/s. Offline, per "
                "frame: %.2f ms",
                report.max_fps, report.offline_ms_per_frame);
  md << row;
  if (refiner && refiner->result.p50_ms > 0.0) {
    std::snprintf(row, sizeof(row), " (%.1fx the streaming p50)",
                  report.offline_ms_per_frame / refiner->result.p50_ms);
    md << row;
  }
  md << ".\n\nCommand: `" << report.command << "`\n";
  return md.str();
}

void WriteLatencyFigure(const E2eReport& report, const std::filesystem::path& path) {
  static const cv::Scalar kColours[] = {{180, 90, 20},  {40, 140, 40},  {30, 30, 200},
                                        {160, 60, 160}, {20, 160, 200}, {90, 90, 90},
                                        {200, 160, 60}, {60, 60, 140}};
  std::vector<viz::CdfSeries> series;
  for (std::size_t i = 0; i < report.runs.size(); ++i) {
    viz::CdfSeries s;
    s.name = RunName(report.runs[i]);
    for (double ms : report.runs[i].result.latencies_ms) {
      if (ms > 0.0) s.values.push_back(ms);
    }
    s.colour = kColours[i % (sizeof(kColours) / sizeof(kColours[0]))];
    series.push_back(std::move(s));
  }
  cv::Mat figure(420, 1400, CV_8UC3);
  cv::Mat cdf = figure(cv::Rect(0, 0, 700, 420));
  cv::Mat histogram = figure(cv::Rect(700, 0, 700, 420));
  viz::DrawCdfChart(cdf, series, "end-to-end latency (intended send to receipt)", "ms");
  viz::DrawHistogramChart(histogram, series, "its distribution", "ms");
  if (!cv::imwrite(path.string(), figure)) {
    throw std::runtime_error("cannot write the latency figure " + path.string());
  }
}

}  // namespace toch::eval
