#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>

#include "cli_util.h"
#include "commands.h"
#include "progress.h"
#include "stream_frame.h"
#include "toch/core/metrics.h"
#include "toch/core/primitives.h"
#include "toch/replay/noise.h"
#include "toch/replay/objects.h"
#include "toch/replay/synth.h"

namespace toch::app {
namespace {

struct DemoArgs {
  std::string out = "demo_out";
  int frames = 60;
  int num_points = 2000;
  std::string weights = "models/streaming/weights.pt";
  std::uint64_t seed = 7;
};

/// The refiner on a tracked grasp: a synthetic mug grasp of a test family (never seen in
/// training), with the balanced noise B, refined frame by frame with the streaming model.
void RunRefineDemo(const DemoArgs& a, const HandModel& model, const RayDevice& device) {
  if (!std::filesystem::is_regular_file(a.weights)) {
    throw std::runtime_error("the streaming model '" + a.weights +
                             "' is missing (run from the repository root, or pass --weights)");
  }
  const replay::GraspTarget target(device, replay::MakeObject(replay::ObjectFamily::kMug, a.seed));
  replay::SequenceSynthesizer synthesizer(model, replay::SequenceSynthesizer::Options{});
  std::optional<replay::SyntheticSequence> clean;
  for (std::uint64_t attempt = 0; !clean; ++attempt) {
    clean = synthesizer.Generate(target, "demo", a.seed + attempt);
  }
  const std::vector<replay::NoiseSet> sets = replay::StandardNoiseSets();
  const auto noise = std::find_if(sets.begin(), sets.end(),
                                  [](const replay::NoiseSet& n) { return n.name == "B"; });
  const std::vector<transports::FrameMsg> noisy =
      replay::ApplyNoise(*noise, clean->frames, 30.0, a.seed);

  filter::ObjectLibrary objects;
  objects.Add(target.object().id, target.object().mesh, a.num_points, 0);
  filter::RefinerOptions options;
  options.streaming_weights = a.weights;
  filter::Refiner refiner(model, device, objects, options);
  const RayScene object_scene(device, target.object().mesh);

  struct Score {
    double mpjpe_mm = 0, pen_max_mm = 0;
  } raw, refined;
  std::map<std::string, int> statuses;
  bool budget_exhausted = false;
  double total_ms = 0;
  ProgressBar progress("refine", static_cast<long>(noisy.size()));
  for (size_t t = 0; t < noisy.size(); ++t) {
    const filter::RefinedFrame out = refiner.Push(ToStreamFrame(noisy[t])).at(0);
    ++statuses[filter::StatusLabel(out)];
    budget_exhausted = budget_exhausted || (out.status == filter::FrameStatus::kDegraded &&
                                            out.fit_status == FitStatus::kBudgetExhausted);
    total_ms += 1e-6 * static_cast<double>(out.times.total_ns);
    const filter::StreamFrame frame = ToStreamFrame(clean->frames[t]);
    const Eigen::Isometry3d T_object_world = frame.T_world_object.inverse();
    const PosedHand truth = model.Pose(model.Transformed(frame.hand, T_object_world));
    for (auto [hand, score] : {std::pair{noisy[t].hand, &raw}, {out.hand, &refined}}) {
      const PosedHand posed = model.Pose(model.Transformed(hand, T_object_world));
      score->mpjpe_mm +=
          MpjpeMm(posed.keypoints, truth.keypoints) / static_cast<double>(noisy.size());
      score->pen_max_mm =
          std::max(score->pen_max_mm, ComputePenetrationDepth(posed.vertices, object_scene).max_mm);
    }
    progress.Advance(1);
  }
  progress.Finish();
  std::printf("refine: %zu frames of a %s grasp of %s, noise B, mean latency %.2f ms/frame\n",
              noisy.size(), replay::GraspTypeName(clean->grasp), target.object().id.c_str(),
              total_ms / static_cast<double>(noisy.size()));
  std::printf("refine: %-8s MPJPE %6.2f mm, max penetration %6.2f mm\n", "raw", raw.mpjpe_mm,
              raw.pen_max_mm);
  std::printf("refine: %-8s MPJPE %6.2f mm, max penetration %6.2f mm\n", "refined",
              refined.mpjpe_mm, refined.pen_max_mm);
  for (const auto& [status, count] : statuses) {
    std::printf("refine: %d %s %s\n", count, count == 1 ? "frame" : "frames", status.c_str());
  }
  if (budget_exhausted) {
    std::printf(
        "refine: budget_exhausted: each such fit ran past its %.0f ms budget, and its frame went "
        "out as the tracker's (the demo runs the library's defaults; `toch refine` reads it from "
        "fitter.time_budget_ms in its config, configs/live.yaml)\n",
        1e3 * options.fitter.time_budget_s);
  }
}

/// The embedded hand approaches a sphere palm first, from 10 cm away to 5 mm inside it. Each
/// frame computes the TOCH field and scores the contact, as the refiner sees it. Then the refiner
/// corrects a tracked grasp (`RunRefineDemo`).
void RunDemo(const DemoArgs& a) {
  constexpr float kRadius = 0.04f;
  constexpr double kStartGap = 0.10, kEndGap = -0.005;
  const HandModel& model = HandModel::Default();
  const RayDevice device;

  // Put the sphere under the palm (the palm faces -y), just touching the closest hand vertex:
  // the gap to a sphere is min_v |v − c| − r, which falls as the centre rises towards the hand.
  const PosedHand rest = model.Pose(HandParams{});
  const Eigen::Vector3d palm =
      (rest.keypoints.row(0) + rest.keypoints.row(1) + rest.keypoints.row(4) +
       rest.keypoints.row(7) + rest.keypoints.row(10))
          .transpose() /
      5.0;
  auto gap_at = [&](double centre_y) {
    const Eigen::RowVector3f c(static_cast<float>(palm.x()), static_cast<float>(centre_y),
                               static_cast<float>(palm.z()));
    return (rest.vertices.rowwise() - c).rowwise().norm().minCoeff() - kRadius;
  };
  double low = palm.y() - 1.0, high = palm.y();
  for (int i = 0; i < 60; ++i) {
    const double mid = 0.5 * (low + high);
    (gap_at(mid) > 0.0 ? low : high) = mid;
  }
  const Vec3f centre(static_cast<float>(palm.x()), static_cast<float>(low),
                     static_cast<float>(palm.z()));
  Mesh object = MakeSphere(kRadius, 64, 128);
  object.vertices.rowwise() += centre.transpose();
  const SurfaceSamples samples = SampleSurface(object, a.num_points, 0);
  const RayScene object_scene(device, object);
  FieldComputer computer(device, object, model.data().faces, model.data().v_template);

  std::filesystem::create_directories(a.out);
  WriteMesh(std::filesystem::path(a.out) / "object.obj", object);
  std::FILE* table = std::fopen((std::filesystem::path(a.out) / "approach.csv").c_str(), "w");
  if (!table) throw std::runtime_error(a.out + ": cannot write approach.csv");
  std::fputs("frame,gap_mm,correspondences,contact_points,iv_cm3,pen_max_mm,field_ms\n", table);

  ProgressBar progress("demo", a.frames);
  double field_ms_total = 0.0;
  for (int f = 0; f < a.frames; ++f) {
    const double gap = kStartGap + (kEndGap - kStartGap) * f / std::max(1, a.frames - 1);
    HandParams params;
    params.trans = {0.0, gap, 0.0};
    const Mesh hand = model.PosedMesh(params);
    const auto start = std::chrono::steady_clock::now();
    const TochField field = computer.Compute(samples.points, samples.normals, hand.vertices);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    field_ms_total += ms;
    int contact = 0;
    for (uint8_t c : ContactMap(field)) contact += c;
    const RayScene hand_scene(device, hand);
    const double iv = IntersectionVolumeCm3(object_scene, hand_scene);
    const PenetrationDepth pen = ComputePenetrationDepth(hand.vertices, object_scene);
    std::fprintf(table, "%d,%.2f,%d,%d,%.4f,%.3f,%.4f\n", f, 1e3 * gap, field.num_correspondences(),
                 contact, iv, pen.max_mm, ms);
    if (f == a.frames - 1)
      WriteFieldCsv(std::filesystem::path(a.out) / "field_last.csv", samples, field);
    if (f == 0 || f == a.frames - 1) {
      WriteMesh(std::filesystem::path(a.out) / (f == 0 ? "hand_first.obj" : "hand_last.obj"), hand);
    }
    progress.Advance(1);
  }
  progress.Finish();
  std::fclose(table);
  std::printf("demo: %d frames, %d object points, mean TOCH field time %.3f ms/frame\n", a.frames,
              a.num_points, field_ms_total / a.frames);
  std::printf("demo: wrote %s/{object,hand_first,hand_last}.obj, approach.csv, field_last.csv\n",
              a.out.c_str());
  RunRefineDemo(a, model, device);
}

}  // namespace

void RegisterDemoCommand(CLI::App& app) {
  auto args = std::make_shared<DemoArgs>();
  auto* cmd = app.add_subcommand(
      "demo",
      "Run the embedded default: fields of the default hand approaching a sphere, then the "
      "refiner on a noisy tracked grasp.");
  cmd->add_option("--out", args->out, "output folder")->capture_default_str();
  cmd->add_option("--frames", args->frames, "frames of the approach")
      ->capture_default_str()
      ->check(CLI::Range(2, 100000));
  cmd->add_option("--num-points", args->num_points, "object samples per frame")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--weights", args->weights, "the streaming model")->capture_default_str();
  cmd->add_option("--seed", args->seed, "seed of the demo's mug, grasp and noise")
      ->capture_default_str();
  cmd->callback([args] { RunDemo(*args); });
}

}  // namespace toch::app
