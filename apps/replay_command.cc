// `toch replay`: plays a recording or a capture onto a PUB socket at its original timing
// (replay/player.h).

#include <pthread.h>
#include <sched.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <thread>
#include <zmq.hpp>

#include "commands.h"
#include "toch/filter/latency.h"
#include "toch/replay/player.h"
#include "toch/transports/zmq_endpoints.h"

namespace toch::app {
namespace {

std::atomic<bool> g_stop{false};
void OnSignal(int) { g_stop = true; }

struct ReplayArgs {
  std::string file;
  std::string endpoint = "tcp://127.0.0.1:5555";
  std::string speed = "1";
  bool loop = false;
  bool connect = false;
  std::vector<std::string> topics = {"frame", "object"};
  int wait_ms = 1000;
  std::string timing_report;
  bool realtime = false;
};

double ParseSpeed(const std::string& speed) {
  if (speed == "max") return 0.0;
  std::size_t used = 0;
  double value = -1.0;
  try {
    value = std::stod(speed, &used);
  } catch (const std::exception&) {
  }
  if (used != speed.size() || !(value > 0.0)) {
    throw std::runtime_error("--speed '" + speed + "': give a positive factor (1, 2, 0.5) or max");
  }
  return value;
}

/// The lateness of the sends in milliseconds: percentiles (as `filter::SummariseLatency` takes
/// them, so that they match the printed ones, and the 99.9th), maximum and mean.
nlohmann::json LatenessJson(std::vector<std::int64_t> lateness_ns) {
  const filter::LatencySummary summary = filter::SummariseLatency(lateness_ns);
  nlohmann::json out;
  out["count"] = summary.count;
  if (lateness_ns.empty()) return out;
  const auto p999 = lateness_ns.begin() + static_cast<std::ptrdiff_t>(
                                              0.999 * static_cast<double>(lateness_ns.size() - 1));
  std::nth_element(lateness_ns.begin(), p999, lateness_ns.end());
  out["p50_ms"] = summary.p50_ms;
  out["p90_ms"] = summary.p90_ms;
  out["p99_ms"] = summary.p99_ms;
  out["p999_ms"] = 1e-6 * static_cast<double>(*p999);
  out["max_ms"] = summary.max_ms;
  out["mean_ms"] = summary.mean_ms;
  return out;
}

/// Writes `--timing-report`: how far each send was from its due time, overall and over the first
/// and the last tenth of the play (an error that accumulated would grow from one to the other).
void WriteTimingReport(const std::string& path, const ReplayArgs& a, double seconds,
                       const replay::PlayStats& stats) {
  const std::vector<std::int64_t>& late = stats.lateness_ns;
  const std::size_t tenth = late.size() / 10;
  nlohmann::json report;
  report["file"] = a.file;
  report["speed"] = a.speed;
  report["loop"] = a.loop;
  report["realtime"] = a.realtime;
  report["sent"] = stats.sent;
  report["duration_s"] = seconds;
  report["clock"] = "steady";
  report["start_steady_ns"] = stats.start_ns;
  report["error"] =
      "actual minus intended send time (start + (t_i - t_0) / speed), when handed to the socket";
  report["send_error_ms"] = LatenessJson(late);
  report["first_tenth_ms"] = LatenessJson({late.begin(), late.begin() + tenth});
  report["last_tenth_ms"] = LatenessJson({late.end() - tenth, late.end()});
  std::ofstream out(path);
  out << report.dump(2) << "\n";
  if (!out) {
    throw std::runtime_error("--timing-report " + path +
                             ": cannot write the report (check the folder exists and is writable)");
  }
}

/// Runs the calling thread, the player's, under `SCHED_FIFO` at the lowest real-time priority:
/// above every ordinary process, so that a busy host does not delay its sends.
void UseRealtimeScheduling() {
  sched_param param{};
  param.sched_priority = sched_get_priority_min(SCHED_FIFO);
  const int error = pthread_setschedparam(pthread_self(), SCHED_FIFO, &param);
  if (error != 0) {
    throw std::runtime_error(
        std::string("--realtime: cannot run the player under SCHED_FIFO (") + std::strerror(error) +
        "): it needs CAP_SYS_NICE or a real-time priority limit (run as root, `sudo setcap "
        "cap_sys_nice+ep toch`, or raise `ulimit -r` to 1), or leave out --realtime");
  }
}

void RunReplay(const ReplayArgs& a) {
  replay::PlayerOptions options;
  options.speed = ParseSpeed(a.speed);
  options.passes = a.loop ? 0 : 1;
  if (a.realtime) {
    UseRealtimeScheduling();
    options.spin = std::chrono::nanoseconds(0);  // a real-time thread wakes on time
  }
  const replay::Playable playable = replay::LoadPlayable(a.file, a.topics);
  const std::vector<replay::TimedMessage>& messages = playable.messages;
  if (playable.truncated) {
    spdlog::warn("{}; playing the {} messages before the cut", *playable.truncated,
                 messages.size());
  }
  if (messages.empty()) {
    throw std::runtime_error(a.file + ": nothing to play (no messages of the topics " +
                             fmt::format("{}", fmt::join(a.topics, ",")) + ")");
  }
  zmq::context_t context(1);
  transports::Publisher::Options pub_options;
  pub_options.attach = a.connect ? transports::Attach::kConnect : transports::Attach::kBind;
  transports::Publisher pub(context, a.endpoint, pub_options);
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  spdlog::info("toch replay: {} messages of {} to {} ({}), speed {}{}", messages.size(), a.file,
               pub.endpoint(), a.connect ? "connect" : "bind", a.speed, a.loop ? ", looped" : "");
  // ZeroMQ drops what a PUB socket sends before a subscriber has joined.
  std::this_thread::sleep_for(std::chrono::milliseconds(a.wait_ms));
  const auto started = std::chrono::steady_clock::now();
  const replay::PlayStats stats = replay::Play(
      messages, options, [&](const replay::TimedMessage& m) { pub.Publish(m.topic, m.payload); },
      g_stop);
  if (!a.timing_report.empty()) {
    WriteTimingReport(
        a.timing_report, a,
        std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count(), stats);
  }
  std::printf("replay: sent %lld messages", static_cast<long long>(stats.sent));
  if (!stats.lateness_ns.empty()) {
    const filter::LatencySummary late = filter::SummariseLatency(stats.lateness_ns);
    std::printf("; send time after due p50 %.3f ms, p99 %.3f ms, max %.3f ms", late.p50_ms,
                late.p99_ms, late.max_ms);
  }
  std::printf("\n");
}

}  // namespace

void RegisterReplayCommand(CLI::App& app) {
  auto args = std::make_shared<ReplayArgs>();
  auto* cmd = app.add_subcommand(
      "replay",
      "Play a recording (.tochrec: its tracked frames) or a capture (.tochcap) onto a PUB socket "
      "at its original timing, as a tracker would send it.");
  cmd->add_option("file", args->file, "the .tochrec or .tochcap file")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--pub", args->endpoint, "endpoint to publish on (toch refine's input)")
      ->capture_default_str();
  cmd->add_option("--speed", args->speed, "playback rate: 1, 2, 0.5, ... or max")
      ->capture_default_str();
  cmd->add_flag("--loop", args->loop, "play again and again, frames renumbered, until stopped");
  cmd->add_flag("--connect", args->connect, "connect to the endpoint instead of binding it");
  cmd->add_option("--topics", args->topics, "topics of a capture to play")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--wait-ms", args->wait_ms,
                  "wait this long for subscribers to join before the first message")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--timing-report", args->timing_report,
                  "write how far each send was from its due time (percentiles, ms) to this JSON "
                  "file when the play ends (Ctrl-C ends a --loop)");
  cmd->add_flag("--realtime", args->realtime,
                "send from a SCHED_FIFO thread, on time on a busy host (needs CAP_SYS_NICE or "
                "root)");
  cmd->callback([args] { RunReplay(*args); });
}

}  // namespace toch::app
