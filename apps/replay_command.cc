// `toch replay`: plays a recording or a capture onto a PUB socket at its original timing
// (replay/player.h).

#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <memory>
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

void RunReplay(const ReplayArgs& a) {
  replay::PlayerOptions options;
  options.speed = ParseSpeed(a.speed);
  options.passes = a.loop ? 0 : 1;
  const std::vector<replay::TimedMessage> messages = replay::LoadPlayable(a.file, a.topics);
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
  const replay::PlayStats stats = replay::Play(
      messages, options, [&](const replay::TimedMessage& m) { pub.Publish(m.topic, m.payload); },
      g_stop);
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
  cmd->callback([args] { RunReplay(*args); });
}

}  // namespace toch::app
