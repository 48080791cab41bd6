// `toch record`: captures a live stream's messages into a `.tochcap` file (replay/recorder.h).

#include <spdlog/spdlog.h>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <memory>

#include "commands.h"
#include "toch/replay/recorder.h"

namespace toch::app {
namespace {

std::atomic<bool> g_stop{false};
void OnSignal(int) { g_stop = true; }

struct RecordArgs {
  replay::RecorderOptions options;
  std::string out;
};

void RunRecord(const RecordArgs& a) {
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  spdlog::info("toch record: {} from {} ({}) into {}", fmt::join(a.options.topics, ","),
               a.options.endpoint, a.options.bind ? "bind" : "connect", a.out);
  const replay::RecorderStats stats = replay::RecordLive(a.options, a.out, g_stop);
  std::printf("record: %lld messages into %s", static_cast<long long>(stats.total), a.out.c_str());
  for (const auto& [topic, count] : stats.per_topic) {
    std::printf(", %s %lld", topic.c_str(), static_cast<long long>(count));
  }
  std::printf("\n");
}

}  // namespace

void RegisterRecordCommand(CLI::App& app) {
  auto args = std::make_shared<RecordArgs>();
  auto* cmd = app.add_subcommand(
      "record",
      "Capture a live stream (frame, refined, stats, object messages) with receive times into a "
      ".tochcap file, flushed as it goes; stop with Ctrl-C or a limit.");
  cmd->add_option("--sub", args->options.endpoint, "endpoint of the publisher to capture")
      ->required();
  cmd->add_option("--out", args->out, "the capture file to write (.tochcap)")->required();
  cmd->add_option("--topics", args->options.topics, "topics to capture, matched exactly")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_flag("--bind", args->options.bind, "bind the endpoint instead of connecting to it");
  cmd->add_option("--duration-s", args->options.duration_s, "stop after this long (0: never)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--max-messages", args->options.max_messages,
                  "stop after this many messages (0: never)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->callback([args] { RunRecord(*args); });
}

}  // namespace toch::app
