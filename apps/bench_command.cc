// `toch bench`: the online refiner's latency, in-process. `--mode stages` (the default) is the
// per-stage scaling benchmark of eval/stage_bench.h: synthetic grasps (the test families, the
// balanced noise B) pushed frame by frame through `filter::Refiner`, as `toch refine` does, with
// the shipped refiner settings (configs/live.yaml, its fit budget included), on objects of about
// 1k, 16k and 100k triangles and at N = 500 to 4000 object points; the wall-clock time of each
// stage is summarised as percentiles. With `--keypoints` each frame's hand goes as its 21
// keypoints instead (protocol 1.2, as a keypoint tracker sends it), and the fit of those
// keypoints into parameters is a stage of its own. `--mode e2e` is the latency over the wire
// (bench_e2e.h). The micro-benchmarks of single stages are under bench/.

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "bench_e2e.h"
#include "cli_util.h"
#include "commands.h"
#include "config.h"
#include "progress.h"
#include "refiner_config.h"
#include "service_config.h"
#include "toch/eval/stage_bench.h"

namespace toch::app {
namespace {

namespace fs = std::filesystem;

/// The frames per sequence of `--quick`: past the warm-up, a few seconds for the whole grid.
constexpr int kQuickFrames = 30;

struct BenchArgs {
  std::string mode = "stages";
  std::string config = "configs/live.yaml";
  /// The options of `--mode e2e` that `stages` does not have.
  E2eArgs e2e;
  int sequences = 4;
  bool quick = false;
  std::uint64_t seed = 1;
  std::vector<int> points = eval::StageBenchOptions{}.points;
  std::vector<int> faces = eval::StageBenchOptions{}.faces;
  std::string out;
  bool keypoints = false;
  HandPaths hand;
};

void WriteFile(const fs::path& path, const std::string& text) {
  std::ofstream stream(path);
  stream << text;
  if (!stream.flush()) throw std::runtime_error("cannot write '" + path.string() + "'");
}

void RunStagesBench(const BenchArgs& a) {
  ConfigNode root = ConfigNode::Load(a.config);
  const RefinerConfig config = LoadRefinerConfig(root, a.config);
  // The service's own keys, which the benchmark does not use; read so that a misspelt key is
  // still refused.
  LoadServiceOptions(root, config);
  root.RejectUnknownKeys();
  RequireWeights(config.options.streaming_weights, a.config, "model.streaming");
  const HandSet hands = LoadHands(a.hand, config.hand);
  const RayDevice device;

  eval::StageBenchOptions options;
  options.points = a.points;
  options.faces = a.faces;
  options.headline_points = config.num_points;
  options.sample_seed = config.sample_seed;
  options.sequences = a.quick ? 1 : a.sequences;
  options.max_frames = a.quick ? kQuickFrames : 0;
  options.seed = a.seed;
  options.keypoints = a.keypoints;
  if (Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());

  ProgressBar progress("bench", eval::StageBenchSteps(options));
  const eval::StageBenchResult result = eval::RunStageBench(
      hands, device, config.options, options, [&progress] { progress.Advance(1); });
  progress.Finish();

  const std::string markdown = eval::StageBenchMarkdown(result);
  std::printf("%s", markdown.c_str());
  if (!a.out.empty()) {
    fs::create_directories(a.out);
    WriteFile(fs::path(a.out) / "stage_bench.md", "# toch bench --mode stages\n\n" + markdown);
    WriteFile(fs::path(a.out) / "stage_bench.json", eval::StageBenchJson(result).dump(2) + "\n");
    std::printf("\nwrote %s and %s\n", (fs::path(a.out) / "stage_bench.md").c_str(),
                (fs::path(a.out) / "stage_bench.json").c_str());
  }
}

}  // namespace

void RegisterBenchCommand(CLI::App& app) {
  auto args = std::make_shared<BenchArgs>();
  auto* cmd = app.add_subcommand(
      "bench",
      "Latency of the online refiner on synthetic grasps with noise B, with the config's refiner\n"
      "settings (the shipped configs/live.yaml by default).\n"
      "--mode stages (in-process): each stage's p50 / p99 (field, network, fit, total) and how it\n"
      "grows with the object's sample points N (at the largest object) and with its triangle\n"
      "count (at the config's refiner.num_points). Prints markdown; --out also writes it and the\n"
      "JSON.\n"
      "--mode e2e (over loopback ZeroMQ): toch refine and a separate toch replay publishing at\n"
      "30, 60 and 120 Hz on one stream and at 30 Hz on four, the highest sustained rate, the One\n"
      "Euro "
      "baseline behind the same transport and the offline mode's cost; latency from each\n"
      "frame's intended send time. Writes DIR/e2e.md, e2e.json and e2e_latency.png (--out,\n"
      "default bench_out).");
  cmd->add_option("--mode", args->mode, "stages (in-process, per stage) or e2e (over the wire)")
      ->capture_default_str()
      ->check(CLI::IsMember({"stages", "e2e"}));
  cmd->add_option("--config", args->config,
                  "refiner config (YAML): the shipped one is what is measured")
      ->capture_default_str();
  auto* sequences =
      cmd->add_option("--sequences", args->sequences, "synthetic sequences pushed through each cell")
          ->capture_default_str()
          ->check(CLI::PositiveNumber);
  cmd->add_flag("--quick", args->quick,
                "a smoke run in seconds, not timings to report: stages, one sequence of " +
                    std::to_string(kQuickFrames) +
                    " frames per cell; e2e, 2 s loads, one rate per method, one step of the rate "
                    "ladder")
      ->excludes(sequences);
  cmd->add_option("--duration-s", args->e2e.duration_s, "e2e: seconds of each load")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--offline-config", args->e2e.offline_config,
                  "e2e: the offline refiner's config, for its cost per frame")
      ->capture_default_str();
  cmd->add_option("--points", args->points, "object sample points N of the N axis")
      ->capture_default_str()
      ->delimiter(',')
      ->check(CLI::PositiveNumber);
  cmd->add_option("--faces", args->faces,
                  "target triangle counts of the triangle axis (the objects re-tessellated; "
                  "1000 to 1000000)")
      ->capture_default_str()
      ->delimiter(',');
  cmd->add_option("--seed", args->seed, "seed of the objects, grasps and noise")
      ->capture_default_str();
  cmd->add_option("--out", args->out,
                  "stages: also write DIR/stage_bench.md and .json; e2e: the report's folder "
                  "(default bench_out) (created if absent)");
  cmd->add_flag("--keypoints", args->keypoints,
                "send each hand as its 21 keypoints (no parameters), timing their fit as the "
                "'keypoints' stage");
  AddHandOptions(*cmd, args->hand);
  cmd->callback([args] {
    if (args->mode == "e2e") {
      E2eArgs e2e = args->e2e;
      e2e.config = args->config;
      e2e.quick = args->quick;
      e2e.seed = args->seed;
      e2e.hand = args->hand;
      if (!args->out.empty()) e2e.out = args->out;
      RunE2eBench(e2e);
    } else {
      RunStagesBench(*args);
    }
  });
}

}  // namespace toch::app
