// `toch bench`: the end-to-end latency of the online refiner, stage by stage. A synthetic grasp
// sequence (an object of a test family, the balanced noise B) is pushed frame by frame through
// `filter::Refiner`, as `toch refine` does in-process, and the wall-clock time of each stage is
// summarised as percentiles. With `--keypoints` each frame's hand goes as its 21 keypoints
// instead (protocol 1.2, as a keypoint tracker sends it), and the fit of those keypoints into
// parameters is a stage of its own. The micro-benchmarks of single stages are under bench/.

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>

#include "bench_e2e.h"
#include "cli_util.h"
#include "commands.h"
#include "config.h"
#include "progress.h"
#include "refiner_config.h"
#include "toch/service/wire.h"
#include "toch/core/hand_observation.h"
#include "toch/filter/latency.h"
#include "toch/replay/noise.h"
#include "toch/replay/objects.h"
#include "toch/replay/synth.h"

namespace toch::app {
namespace {

struct BenchArgs {
  std::string mode = "stages";
  E2eArgs e2e;
  std::string config = "configs/bench.yaml";
  int sequences = 4;
  std::uint64_t seed = 1;
  std::string json;
  bool keypoints = false;
  HandPaths hand;
};

void RunBench(const BenchArgs& a) {
  ConfigNode root = ConfigNode::Load(a.config);
  const RefinerConfig config = LoadRefinerConfig(root, a.config);
  root.RejectUnknownKeys();
  RequireWeights(config.options.streaming_weights, a.config, "model.streaming");
  const HandSet hands = LoadHands(a.hand, config.hand);
  const RayDevice device;
  replay::SequenceSynthesizer synthesizer(hands.right(), replay::SequenceSynthesizer::Options{});
  const std::vector<replay::NoiseSet> sets = replay::StandardNoiseSets();
  const auto noise = std::find_if(sets.begin(), sets.end(),
                                  [](const replay::NoiseSet& n) { return n.name == "B"; });
  if (noise == sets.end()) throw std::logic_error("the standard noise sets have no B");

  filter::StageLatencies latencies;
  std::map<std::string, int> statuses;
  ProgressBar progress("bench", a.sequences);
  for (int s = 0; s < a.sequences; ++s) {
    const auto family = s % 2 ? replay::ObjectFamily::kBottle : replay::ObjectFamily::kMug;
    const replay::GraspTarget target(device, replay::MakeObject(family, a.seed + s));
    std::optional<replay::SyntheticSequence> sequence;
    for (std::uint64_t attempt = 0; !sequence; ++attempt) {
      sequence = synthesizer.Generate(target, "bench", a.seed + 1000 * s + attempt);
    }
    filter::ObjectLibrary objects;
    objects.Add(target.object().id, target.object().mesh, config.num_points, config.sample_seed);
    filter::Refiner refiner(hands, device, objects, config.options);
    const auto noisy = replay::ApplyNoise(*noise, sequence->frames, 30.0, a.seed + s);
    for (const transports::FrameMsg& m : noisy) {
      filter::StreamFrame frame = service::ToStreamFrame(m);
      if (a.keypoints) {
        HandObservation seen;
        seen.keypoints = hands.For(m.hand.side).Pose(m.hand).keypoints;
        frame.observation = seen;
      }
      for (const filter::RefinedFrame& f : refiner.Push(frame)) {
        ++statuses[filter::StatusLabel(f)];
        latencies.Add(f.times);
      }
    }
    progress.Advance(1);
  }
  progress.Finish();

  nlohmann::json out;
  const std::size_t frames = latencies.stages().back().samples_ns->size();
  out["frames"] = frames;
  out["points"] = config.num_points;
  out["statuses"] = statuses;
  out["input"] = a.keypoints ? "keypoints" : "parameters";
  std::printf("%-8s %8s %8s %8s %8s %8s   (ms, %zu frames, %d object points)\n", "stage", "p50",
              "p90", "p99", "max", "mean", frames, config.num_points);
  for (const auto& [name, samples] : latencies.stages()) {
    const filter::LatencySummary s = filter::SummariseLatency(*samples);
    std::printf("%-8s %8.3f %8.3f %8.3f %8.3f %8.3f\n", name, s.p50_ms, s.p90_ms, s.p99_ms,
                s.max_ms, s.mean_ms);
    out["stages"][name] = {{"p50_ms", s.p50_ms},
                           {"p90_ms", s.p90_ms},
                           {"p99_ms", s.p99_ms},
                           {"max_ms", s.max_ms},
                           {"mean_ms", s.mean_ms}};
  }
  for (const auto& [status, count] : statuses)
    std::printf("%s: %d frames\n", status.c_str(), count);
  if (!a.json.empty()) {
    std::ofstream(a.json) << out.dump(2) << "\n";
  }
}

}  // namespace

void RegisterBenchCommand(CLI::App& app) {
  auto args = std::make_shared<BenchArgs>();
  auto* cmd = app.add_subcommand(
      "bench",
      "Latency: per stage in-process (--mode stages), or end to end over loopback ZeroMQ with "
      "toch refine and a separate publisher at 30, 60 and 120 Hz, four streams, the highest "
      "sustained rate, the One Euro baseline and the offline mode (--mode e2e).");
  cmd->add_option("--mode", args->mode, "stages (in-process, per stage) or e2e (over the wire)")
      ->check(CLI::IsMember({"stages", "e2e"}))
      ->capture_default_str();
  cmd->add_option("--config", args->config,
                  "refiner config (YAML); for e2e, the service's (default configs/live.yaml)");
  cmd->add_option("--out", args->e2e.out, "e2e: folder of the report (e2e.md, .json, .png)")
      ->capture_default_str();
  cmd->add_option("--duration-s", args->e2e.duration_s, "e2e: seconds of each load")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--offline-config", args->e2e.offline_config,
                  "e2e: the offline refiner's config, for its cost per frame")
      ->capture_default_str();
  cmd->add_flag("--quick", args->e2e.quick,
                "e2e: 2 s loads, one rate per method, one step of the rate ladder (a smoke run)");
  cmd->add_option("--sequences", args->sequences, "synthetic sequences to push")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--seed", args->seed, "seed of the objects, grasps and noise")
      ->capture_default_str();
  cmd->add_option("--json", args->json, "also write the summary as JSON");
  cmd->add_flag("--keypoints", args->keypoints,
                "send each hand as its 21 keypoints (no parameters), timing their fit as the "
                "'keypoints' stage");
  AddHandOptions(*cmd, args->hand);
  cmd->callback([args, cmd] {
    if (args->mode == "e2e") {
      if (cmd->count("--config") > 0) args->e2e.config = args->config;
      args->e2e.seed = args->seed;
      args->e2e.hand = args->hand;
      RunE2eBench(args->e2e);
    } else {
      RunBench(*args);
    }
  });
}

}  // namespace toch::app
