// `toch bench`: the end-to-end latency of the online refiner, stage by stage. A synthetic grasp
// sequence (an object of a test family, the balanced noise B) is pushed frame by frame through
// `filter::Refiner`, as `toch refine` does in-process, and the wall-clock time of each stage is
// summarised as percentiles. The micro-benchmarks of single stages are under bench/.

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>

#include "cli_util.h"
#include "commands.h"
#include "config.h"
#include "progress.h"
#include "refiner_config.h"
#include "stream_frame.h"
#include "toch/replay/noise.h"
#include "toch/replay/objects.h"
#include "toch/replay/synth.h"

namespace toch::app {
namespace {

struct BenchArgs {
  std::string config = "configs/bench.yaml";
  int sequences = 4;
  std::uint64_t seed = 1;
  std::string json;
};

struct Summary {
  double p50_ms = 0, p90_ms = 0, p99_ms = 0, max_ms = 0, mean_ms = 0;
};

Summary Summarise(std::vector<std::int64_t> ns) {
  Summary s;
  if (ns.empty()) return s;
  std::sort(ns.begin(), ns.end());
  auto at = [&](double q) {
    return 1e-6 * static_cast<double>(ns[static_cast<size_t>(q * (ns.size() - 1))]);
  };
  s.p50_ms = at(0.5);
  s.p90_ms = at(0.9);
  s.p99_ms = at(0.99);
  s.max_ms = 1e-6 * static_cast<double>(ns.back());
  double total = 0;
  for (std::int64_t v : ns) total += static_cast<double>(v);
  s.mean_ms = 1e-6 * total / static_cast<double>(ns.size());
  return s;
}

void RunBench(const BenchArgs& a) {
  ConfigNode root = ConfigNode::Load(a.config);
  const RefinerConfig config = LoadRefinerConfig(root, a.config);
  root.RejectUnknownKeys();
  RequireWeights(config.options.streaming_weights, a.config, "model.streaming");
  const HandModel& model = HandModel::Default();
  const RayDevice device;
  replay::SequenceSynthesizer synthesizer(model, replay::SequenceSynthesizer::Options{});
  const std::vector<replay::NoiseSet> sets = replay::StandardNoiseSets();
  const auto noise = std::find_if(sets.begin(), sets.end(),
                                  [](const replay::NoiseSet& n) { return n.name == "B"; });
  if (noise == sets.end()) throw std::logic_error("the standard noise sets have no B");

  std::vector<std::int64_t> field, network, fit, total;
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
    filter::Refiner refiner(model, device, objects, config.options);
    const auto noisy = replay::ApplyNoise(*noise, sequence->frames, 30.0, a.seed + s);
    for (const transports::FrameMsg& m : noisy) {
      for (const filter::RefinedFrame& f : refiner.Push(ToStreamFrame(m))) {
        ++statuses[filter::StatusLabel(f)];
        field.push_back(f.times.field_ns);
        total.push_back(f.times.total_ns);
        if (f.times.network_ns > 0) network.push_back(f.times.network_ns);
        if (f.times.fit_ns > 0) fit.push_back(f.times.fit_ns);
      }
    }
    progress.Advance(1);
  }
  progress.Finish();

  nlohmann::json out;
  out["frames"] = total.size();
  out["points"] = config.num_points;
  out["statuses"] = statuses;
  std::printf("%-8s %8s %8s %8s %8s %8s   (ms, %zu frames, %d object points)\n", "stage", "p50",
              "p90", "p99", "max", "mean", total.size(), config.num_points);
  for (const auto& [name, samples] :
       {std::pair{"field", &field}, {"network", &network}, {"fit", &fit}, {"total", &total}}) {
    const Summary s = Summarise(*samples);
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
      "bench", "Latency of the online refiner per stage, on synthetic grasps with noise B.");
  cmd->add_option("--config", args->config, "refiner config (YAML)")->capture_default_str();
  cmd->add_option("--sequences", args->sequences, "synthetic sequences to push")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--seed", args->seed, "seed of the objects, grasps and noise")
      ->capture_default_str();
  cmd->add_option("--json", args->json, "also write the summary as JSON");
  cmd->callback([args] { RunBench(*args); });
}

}  // namespace toch::app
