// `toch refine`: the ZeroMQ service around `filter::Refiner`. Frames arrive on a SUB socket
// (topics `frame` and `object`), each stream gets its own refiner, corrected frames leave on a PUB
// socket (`refined`), and the stage latencies go out once per interval (`stats`). A frame with no
// object, or an unknown one, is answered too: passed through (refiner.h).

#include <spdlog/spdlog.h>

#include <algorithm>
#include <csignal>
#include <iostream>
#include <map>
#include <memory>
#include <set>

#include "cli_util.h"
#include "commands.h"
#include "config.h"
#include "refiner_config.h"
#include "stream_frame.h"
#include "toch/filter/network_hand.h"
#include "toch/filter/refiner.h"
#include "toch/transports/codec.h"
#include "toch/transports/zmq_endpoints.h"

namespace toch::app {
namespace {

using Clock = std::chrono::steady_clock;
namespace tp = transports;

volatile std::sig_atomic_t g_stop = 0;
void OnSignal(int) { g_stop = 1; }

struct RefineArgs {
  std::string config = "configs/live.yaml";
  std::string input;
  std::string output;
  std::string weights;
  std::vector<std::string> objects;
  long max_frames = 0;
  double idle_exit_s = 0.0;
  HandPaths hand;
};

struct ServiceConfig {
  std::string input = "tcp://127.0.0.1:5555";
  bool input_bind = false;
  std::string output = "tcp://127.0.0.1:5556";
  bool output_bind = true;
  double stats_interval_s = 1.0;
  RefinerConfig refiner;
};

ServiceConfig LoadServiceConfig(const std::string& path) {
  ServiceConfig c;
  ConfigNode root = ConfigNode::Load(path);
  ConfigNode input = root.Child("input");
  input.Get("endpoint", c.input);
  input.Get("bind", c.input_bind);
  input.RejectUnknownKeys();
  ConfigNode output = root.Child("output");
  output.Get("endpoint", c.output);
  output.Get("bind", c.output_bind);
  output.RejectUnknownKeys();
  root.Get("stats_interval_s", c.stats_interval_s);
  if (!(c.stats_interval_s > 0.0)) throw root.Error("stats_interval_s", "must be positive");
  c.refiner = LoadRefinerConfig(root, path);
  root.RejectUnknownKeys();
  return c;
}

/// Latency samples of one stats interval, per stage.
class LatencyWindow {
 public:
  void Add(const tp::StageLatenciesNs& l) {
    decode_.push_back(l.decode_ns);
    field_.push_back(l.field_ns);
    network_.push_back(l.network_ns);
    fit_.push_back(l.fit_ns);
    total_.push_back(l.total_ns);
  }
  tp::StageLatencyPercentiles TakePercentiles() {
    tp::StageLatencyPercentiles p;
    p.decode = Take(decode_);
    p.field = Take(field_);
    p.network = Take(network_);
    p.fit = Take(fit_);
    p.total = Take(total_);
    return p;
  }

 private:
  static tp::LatencyPercentilesNs Take(std::vector<std::int64_t>& v) {
    tp::LatencyPercentilesNs p;
    if (!v.empty()) {
      std::sort(v.begin(), v.end());
      auto at = [&](double q) {
        return v[static_cast<size_t>(q * static_cast<double>(v.size() - 1))];
      };
      p = {at(0.5), at(0.9), at(0.99), v.back()};
    }
    v.clear();
    return p;
  }
  std::vector<std::int64_t> decode_, field_, network_, fit_, total_;
};

void RunRefine(const RefineArgs& a) {
  ServiceConfig config = LoadServiceConfig(a.config);
  if (!a.input.empty()) config.input = a.input;
  if (!a.output.empty()) config.output = a.output;
  auto& weights = config.refiner.options.lookahead == 0 ? config.refiner.options.streaming_weights
                                                        : config.refiner.options.offline_weights;
  if (!a.weights.empty()) weights = a.weights;
  RequireWeights(weights, a.weights.empty() ? a.config : "--weights",
                 config.refiner.options.lookahead == 0 ? "model.streaming" : "model.offline");
  const HandSet hands = LoadHands(a.hand, config.refiner.hand);
  filter::CheckWeightsServe(filter::ReadNetworkOptions(weights), hands);
  const RayDevice device;
  filter::ObjectLibrary objects;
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

  zmq::context_t context(1);
  tp::Subscriber::Options sub_options;
  sub_options.attach = config.input_bind ? tp::Attach::kBind : tp::Attach::kConnect;
  tp::Subscriber sub(context, config.input,
                     {std::string(tp::kFrameTopic), std::string(tp::kObjectTopic)}, sub_options);
  tp::Publisher::Options pub_options;
  pub_options.attach = config.output_bind ? tp::Attach::kBind : tp::Attach::kConnect;
  tp::Publisher pub(context, config.output, pub_options);
  spdlog::info("toch refine: frames from {} ({}), refined to {} ({})", sub.endpoint(),
               config.input_bind ? "bind" : "connect", pub.endpoint(),
               config.output_bind ? "bind" : "connect");

  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  std::map<std::string, std::unique_ptr<filter::Refiner>> streams;
  std::set<std::string> unknown_objects;
  tp::StatsMsg stats;
  LatencyWindow latencies;
  long frames = 0;
  auto stats_start = Clock::now(), last_message = Clock::now();
  auto reject = [&](const std::string& reason, const std::string& what) {
    ++stats.rejected[reason];
    spdlog::warn("rejected a message ({}): {}", reason, what);
  };
  while (!g_stop && (a.max_frames == 0 || frames < a.max_frames)) {
    const std::optional<tp::Received> message = sub.Receive(std::chrono::milliseconds(50));
    const auto now = Clock::now();
    if (message) {
      last_message = now;
      ++stats.received;
      if (message->topic == tp::kObjectTopic) {
        auto decoded = tp::DecodeObject(message->payload);
        if (!decoded) {
          reject(std::string(tp::DecodeReasonName(decoded.error().reason)),
                 decoded.error().message);
        } else {
          try {
            objects.Add(decoded.value().id, decoded.value().mesh, config.refiner.num_points,
                        config.refiner.sample_seed);
            unknown_objects.erase(decoded.value().id);
            spdlog::info("registered object '{}'", decoded.value().id);
          } catch (const std::invalid_argument& e) {
            reject("bad_object", e.what());
          }
        }
      } else {
        const auto decode_start = Clock::now();
        auto decoded = tp::DecodeFrame(message->payload, hands);
        const std::int64_t decode_ns =
            std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - decode_start)
                .count();
        if (!decoded) {
          reject(std::string(tp::DecodeReasonName(decoded.error().reason)),
                 decoded.error().message);
        } else {
          const std::string& object_id = decoded.value().object.id;
          if (!object_id.empty() && objects.Find(object_id) == nullptr &&
              unknown_objects.insert(object_id).second) {
            spdlog::warn(
                "frames name the unknown object '{}': their hands are passed through "
                "(smoothed) until it is registered; register its mesh with --object "
                "{}=PATH, under objects: in the config, or with an object message",
                object_id, object_id);
          }
          auto& refiner = streams[decoded.value().stream];
          if (!refiner) {
            refiner =
                std::make_unique<filter::Refiner>(hands, device, objects, config.refiner.options);
          }
          for (const filter::RefinedFrame& f : refiner->Push(ToStreamFrame(decoded.value()))) {
            const tp::RefinedMsg out = ToRefinedMsg(f, decode_ns);
            pub.Publish(tp::kRefinedTopic, tp::Encode(out));
            latencies.Add(out.latency);
            ++stats.published;
          }
          ++frames;
        }
      }
    }
    const double since_stats = std::chrono::duration<double>(now - stats_start).count();
    if (since_stats >= config.stats_interval_s) {
      stats.t_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                       std::chrono::system_clock::now().time_since_epoch())
                       .count();
      stats.window_ns = static_cast<std::int64_t>(since_stats * 1e9);
      stats.latency = latencies.TakePercentiles();
      pub.Publish(tp::kStatsTopic, tp::Encode(stats));
      stats = tp::StatsMsg();
      stats_start = now;
    }
    if (a.idle_exit_s > 0.0 &&
        std::chrono::duration<double>(now - last_message).count() > a.idle_exit_s) {
      spdlog::info("no message for {} s: exiting", a.idle_exit_s);
      break;
    }
  }
  for (auto& [name, refiner] : streams) {
    for (const filter::RefinedFrame& f : refiner->Flush()) {
      pub.Publish(tp::kRefinedTopic, tp::Encode(ToRefinedMsg(f, 0)));
    }
  }
  spdlog::info("toch refine: {} frames refined over {} streams", frames, streams.size());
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
  cmd->callback([args] { RunRefine(*args); });
}

}  // namespace toch::app
