// `toch refine`: reads the service's config and arguments and runs `service::RefineService`
// (service/refine_service.h).

#include <spdlog/spdlog.h>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <memory>

#include "cli_util.h"
#include "commands.h"
#include "config.h"
#include "refiner_config.h"
#include "service_config.h"
#include "toch/filter/network_hand.h"
#include "toch/filter/refiner.h"
#include "toch/service/refine_service.h"

namespace toch::app {
namespace {

std::atomic<bool> g_stop{false};
void OnSignal(int) { g_stop = true; }

service::StreamShard ParseShard(const std::string& spec) {
  service::StreamShard shard;
  unsigned index = 0, count = 0;
  char tail = 0;
  if (std::sscanf(spec.c_str(), "%u/%u%c", &index, &count, &tail) != 2) {
    throw std::runtime_error("--shard '" + spec + "': expected INDEX/COUNT, e.g. 0/2");
  }
  shard.index = index;
  shard.count = count;
  if (Status s = shard.Validate(); !s.ok()) throw std::runtime_error("--shard: " + s.message());
  return shard;
}

struct RefineArgs {
  std::string config = "configs/live.yaml";
  std::string input;
  std::string output;
  std::string weights;
  std::vector<std::string> objects;
  long max_frames = 0;
  double idle_exit_s = 0.0;
  int workers = -1;
  std::string queue;
  std::string method;
  std::string shard;
  HandPaths hand;
};

struct ServiceConfig {
  service::ServiceOptions service;
  RefinerConfig refiner;
};

ServiceConfig LoadServiceConfig(const std::string& path) {
  ServiceConfig c;
  ConfigNode root = ConfigNode::Load(path);
  c.refiner = LoadRefinerConfig(root, path);
  c.service = LoadServiceOptions(root, c.refiner);
  root.RejectUnknownKeys();
  return c;
}

void RunRefine(const RefineArgs& a) {
  // Installed first: a signal during the seconds of loading still ends the command cleanly.
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  spdlog::info("toch refine: loading {} and the models", a.config);
  ServiceConfig config = LoadServiceConfig(a.config);
  if (!a.input.empty()) config.service.input = a.input;
  if (!a.output.empty()) config.service.output = a.output;
  if (a.workers >= 0) config.service.workers = a.workers;
  // The options' values are checked by the parser (IsMember).
  if (!a.queue.empty()) config.service.queue = *service::ParseQueuePolicy(a.queue);
  if (!a.shard.empty()) config.service.shard = ParseShard(a.shard);
  if (!a.method.empty()) config.service.method = *service::ParseStreamMethod(a.method);
  filter::RefinerOptions& options = config.refiner.options;
  auto& weights = options.lookahead == 0 ? options.streaming_weights : options.offline_weights;
  if (!a.weights.empty()) weights = a.weights;
  RequireWeights(weights, a.weights.empty() ? a.config : "--weights",
                 options.lookahead == 0 ? "model.streaming" : "model.offline");
  const HandSet hands = LoadHands(a.hand, config.refiner.hand);
  filter::CheckWeightsServe(filter::ReadNetworkOptions(weights), hands);
  const RayDevice device;
  filter::ObjectLibrary objects(device);
  for (const auto& [id, path] : config.refiner.objects) {
    objects.Add(id, ReadMesh(path), config.refiner.num_points, config.refiner.sample_seed);
  }
  for (const std::string& spec : a.objects) {
    const auto eq = spec.find('=');
    if (eq == std::string::npos || eq == 0) {
      throw std::runtime_error("--object '" + spec + "': expected ID=PATH");
    }
    objects.Add(spec.substr(0, eq), ReadMesh(spec.substr(eq + 1)), config.refiner.num_points,
                config.refiner.sample_seed);
  }
  if (g_stop) return;
  service::RefineService refine(config.service, hands, options, device, objects);
  if (g_stop) return;
  const service::ServiceOptions& s = config.service;
  spdlog::info(
      "toch refine: frames from {} ({}), refined to {} ({}); {} workers, queue {}, shard {} of {}",
      refine.input_endpoint(), s.input_bind ? "bind" : "connect", refine.output_endpoint(),
      s.output_bind ? "bind" : "connect", s.ResolvedWorkers(), service::QueuePolicyName(s.queue),
      s.shard.index, s.shard.count);
  const service::RunSummary summary = refine.Run(g_stop, {a.max_frames, a.idle_exit_s});
  spdlog::info("toch refine: {} frames over {} streams", summary.frames, summary.streams);
}

}  // namespace

void RegisterRefineCommand(CLI::App& app) {
  auto args = std::make_shared<RefineArgs>();
  auto* cmd = app.add_subcommand(
      "refine", "Serve: subscribe to tracked frames over ZeroMQ, publish corrected frames.");
  cmd->add_option("--config", args->config, "service config (YAML)")->capture_default_str();
  cmd->add_option("--input", args->input,
                  "endpoint of the tracker's frames (overrides the config)");
  cmd->add_option("--output", args->output,
                  "endpoint of the refined frames (overrides the config)");
  cmd->add_option("--weights", args->weights,
                  "the denoiser's weights (overrides the config's model.streaming, or "
                  "model.offline when refiner.lookahead > 0)");
  cmd->add_option("--object", args->objects, "register an object mesh: ID=PATH (repeatable)");
  AddHandOptions(*cmd, args->hand);
  cmd->add_option("--max-frames", args->max_frames, "exit after this many frames (0: never)")
      ->capture_default_str();
  cmd->add_option("--idle-exit-s", args->idle_exit_s,
                  "exit when no message arrived for this long (0: never)")
      ->capture_default_str();
  cmd->add_option("--workers", args->workers,
                  "worker threads, each serving its share of the streams (overrides "
                  "service.workers; 0: one per core)")
      ->check(CLI::Range(0, 256));
  cmd->add_option("--queue", args->queue,
                  "per-stream queue policy: latest (answer the newest frame, drop older ones) or "
                  "all (answer every frame in order; replay) (overrides service.queue)")
      ->check(CLI::IsMember({"latest", "all"}));
  cmd->add_option("--method", args->method,
                  "refiner (the product) or one_euro (only a One Euro filter: the baseline "
                  "behind the same transport) (overrides service.method)")
      ->check(CLI::IsMember({"refiner", "one_euro"}));
  cmd->add_option("--shard", args->shard,
                  "serve only the streams of shard INDEX of COUNT, e.g. 0/2, when several "
                  "toch refine processes share the trackers (overrides service.shard)");
  cmd->callback([args] { RunRefine(*args); });
}

}  // namespace toch::app
