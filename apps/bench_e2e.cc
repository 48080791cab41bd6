#include "bench_e2e.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "child_process.h"
#include "cli_util.h"
#include "config.h"
#include "offline_config.h"
#include "progress.h"
#include "refiner_config.h"
#include "toch/eval/e2e_report.h"
#include "toch/eval/wire_load.h"
#include "toch/filter/offline.h"
#include "toch/replay/noise.h"
#include "toch/replay/objects.h"
#include "toch/replay/synth.h"
#include "toch/service/wire.h"

namespace toch::app {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

/// The triangles of the benchmark's object: a scanned object's order of magnitude.
constexpr int kObjectFaces = 100'000;

/// The tracked sequence every load cycles through: a synthetic grasp of a test family with the
/// balanced noise B, at 30 Hz, on that family's object re-tessellated to `kObjectFaces` (the
/// same shape: the grasp is synthesised on the default tessellation).
struct BenchSequence {
  replay::SynthObject object;
  std::vector<transports::FrameMsg> noisy;
};

BenchSequence MakeSequence(const HandSet& hands, const RayDevice& device, std::uint64_t seed) {
  BenchSequence out;
  const replay::GraspTarget target(device, replay::MakeObject(replay::ObjectFamily::kMug, seed));
  replay::SequenceSynthesizer synthesizer(hands.right(), replay::SequenceSynthesizer::Options{});
  std::optional<replay::SyntheticSequence> clean;
  for (std::uint64_t s = seed; !clean; ++s) clean = synthesizer.Generate(target, "bench", s);
  out.noisy = replay::ApplyNoise(replay::StandardNoiseSet("B"), clean->frames, 30.0, seed);
  out.object = replay::MakeObjectWithFaces(replay::ObjectFamily::kMug, seed, kObjectFaces);
  out.object.id = target.object().id;  // the id the frames name
  return out;
}

struct RunSpec {
  std::string method;
  std::string queue;
  eval::LoadPlan plan;
};

/// One load through a fresh `toch refine`: the children, the receipts, the measure.
eval::E2eRun RunOnce(const E2eArgs& a, const RunSpec& spec, const BenchSequence& sequence,
                     const std::string& object_spec, const fs::path& dir) {
  const std::string tag = spec.method + "_" + std::to_string(static_cast<int>(spec.plan.rate_hz)) +
                          "hz_x" + std::to_string(spec.plan.streams) + "_" + spec.queue;
  const int frames_port = FreeLoopbackPort();
  int refined_port = FreeLoopbackPort();
  while (refined_port == frames_port) refined_port = FreeLoopbackPort();
  const std::string frames = "tcp://127.0.0.1:" + std::to_string(frames_port);
  const std::string refined = "tcp://127.0.0.1:" + std::to_string(refined_port);

  const eval::Load load = eval::MakeLoad(sequence.noisy, spec.plan);
  const fs::path capture = dir / (tag + ".tochcap");
  {
    replay::CaptureWriter writer(capture);
    for (const replay::CapturedMessage& m : load.messages) writer.Append(m);
  }
  std::vector<std::string> refine_args = {"refine",    "--config",      a.config,   "--input",
                                          frames,      "--output",      refined,    "--object",
                                          object_spec, "--queue",       spec.queue, "--method",
                                          spec.method, "--idle-exit-s", "60"};
  if (!a.hand.model.empty()) refine_args.insert(refine_args.end(), {"--hand", a.hand.model});
  if (!a.hand.left_model.empty()) {
    refine_args.insert(refine_args.end(), {"--hand-left", a.hand.left_model});
  }
  ChildProcess refine("toch refine", refine_args, dir / (tag + "_refine.log"));
  WaitUntilListening(refine, refined_port, std::chrono::seconds(120));
  eval::ReceiptCollector collector(refined);
  for (int i = 0; i < 500 && !collector.ready(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  if (!collector.ready()) {
    throw std::runtime_error("no ready message from toch refine on " + refined +
                             "; its log: " + refine.log().string());
  }
  const fs::path timing = dir / (tag + "_timing.json");
  const eval::ProcessUsage before = eval::ReadProcessUsage(refine.pid());
  const auto started = Clock::now();
  ChildProcess player("toch replay",
                      {"replay", capture.string(), "--pub", frames, "--speed", "1", "--wait-ms",
                       "1500", "--timing-report", timing.string()},
                      dir / (tag + "_replay.log"));
  if (!player.Wait(
          std::chrono::milliseconds(static_cast<long>(1e3 * spec.plan.duration_s) + 60'000))) {
    throw std::runtime_error("toch replay did not finish; its log: " + player.log().string());
  }
  // The last answers are in flight: wait for them, or for a second.
  const auto drain = Clock::now() + std::chrono::seconds(1);
  while (collector.count() < load.planned.size() && Clock::now() < drain) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  const double wall_s =
      std::chrono::duration<double>(Clock::now() - started).count() - 1.5;  // the replay's wait
  const eval::ProcessUsage after = eval::ReadProcessUsage(refine.pid());
  refine.Stop(std::chrono::seconds(30));
  const std::vector<eval::Receipt> receipts = collector.Stop();

  std::ifstream report(timing);
  const nlohmann::json played = nlohmann::json::parse(report);
  eval::E2eRun run;
  run.method = spec.method;
  run.queue = spec.queue;
  run.plan = spec.plan;
  run.result = eval::Measure(load.planned, played.at("start_steady_ns").get<std::int64_t>(),
                             receipts, spec.plan.duration_s);
  run.cpu_cores = wall_s > 0.0 ? (after.cpu_s - before.cpu_s) / wall_s : 0.0;
  run.peak_rss_mib = after.peak_rss_mib;
  return run;
}

/// The offline refiner's wall time per frame on the sequence, in-process.
double OfflineMsPerFrame(const E2eArgs& a, const HandSet& hands, const RayDevice& device,
                         const BenchSequence& sequence, std::size_t max_frames) {
  const OfflineConfig config = LoadOfflineConfig(a.offline_config);
  RequireWeights(config.options.weights, a.offline_config, "model.offline");
  filter::OfflineRefiner refiner(hands, device, config.options);
  const SurfaceSamples samples =
      SampleSurface(sequence.object.mesh, config.num_points, config.sample_seed);
  std::vector<filter::TrackedFrame> frames;
  for (const transports::FrameMsg& m : sequence.noisy) {
    if (frames.size() == max_frames) break;
    frames.push_back(service::ToTrackedFrame(m));
  }
  const auto start = Clock::now();
  refiner.Run(sequence.object.mesh, samples, frames);
  return 1e3 * std::chrono::duration<double>(Clock::now() - start).count() /
         static_cast<double>(frames.size());
}

}  // namespace

void RunE2eBench(const E2eArgs& a) {
  ConfigNode root = ConfigNode::Load(a.config);
  const RefinerConfig config = LoadRefinerConfig(root, a.config);
  RequireWeights(config.options.streaming_weights, a.config, "model.streaming");
  const HandSet hands = LoadHands(a.hand, config.hand);
  const RayDevice device;
  const BenchSequence sequence = MakeSequence(hands, device, a.seed);
  const fs::path dir = fs::path(a.out) / "e2e";
  fs::create_directories(dir);
  const fs::path mesh = dir / (sequence.object.id + ".obj");
  WriteMesh(mesh, sequence.object.mesh);
  const std::string object_spec = sequence.object.id + "=" + mesh.string();

  const double duration = a.quick ? 2.0 : a.duration_s;
  std::vector<RunSpec> specs;
  for (const char* method : {"refiner", "one_euro"}) {
    for (const auto& [rate, streams] : a.quick ? std::vector<std::pair<double, int>>{{30.0, 1}}
                                               : std::vector<std::pair<double, int>>{
                                                     {30.0, 1}, {60.0, 1}, {120.0, 1}, {30.0, 4}}) {
      specs.push_back({method, "latest", {rate, streams, duration}});
    }
  }
  const std::vector<double> ladder =
      a.quick ? std::vector<double>{60.0} : std::vector<double>{100, 150, 200, 300, 400, 600};
  ProgressBar progress("bench e2e", static_cast<int>(specs.size() + ladder.size() + 1));
  eval::E2eReport report;
  report.machine = eval::MachineDescription();
  report.object_faces = sequence.object.mesh.num_faces();
  report.object_points = config.num_points;
  std::ostringstream command;
  command << "toch bench --mode e2e --config " << a.config;
  if (a.quick) {
    command << " --quick";
  } else {
    command << " --duration-s " << duration;
  }
  report.command = command.str();
  for (const RunSpec& spec : specs) {
    report.runs.push_back(RunOnce(a, spec, sequence, object_spec, dir));
    progress.Advance(1);
  }
  for (const double rate : ladder) {
    const eval::E2eRun run =
        RunOnce(a, {"refiner", "all", {rate, 1, a.quick ? 2.0 : 4.0}}, sequence, object_spec, dir);
    const bool sustained = run.result.Sustained();
    report.max_fps_ladder.emplace_back(rate, sustained);
    progress.Advance(1);
    if (!sustained) break;
    report.max_fps = rate;
  }
  report.offline_ms_per_frame =
      OfflineMsPerFrame(a, hands, device, sequence, a.quick ? 30 : sequence.noisy.size());
  progress.Advance(1);
  progress.Finish();

  const std::string markdown = eval::ToMarkdown(report);
  std::printf("%s", markdown.c_str());
  std::ofstream(fs::path(a.out) / "e2e.md") << markdown;
  std::ofstream(fs::path(a.out) / "e2e.json") << eval::ToJson(report).dump(2) << "\n";
  eval::WriteLatencyFigure(report, fs::path(a.out) / "e2e_latency.png");
  std::printf("bench: wrote %s/e2e.md, e2e.json and e2e_latency.png\n", a.out.c_str());
}

}  // namespace toch::app
