#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>

#include "cli_util.h"
#include "commands.h"
#include "demo_figures.h"
#include "progress.h"
#include "stream_frame.h"
#include "toch/core/metrics.h"
#include "toch/core/primitives.h"
#include "toch/filter/latency.h"
#include "toch/replay/evaluation.h"
#include "toch/replay/noise.h"
#include "toch/replay/objects.h"
#include "toch/replay/synth.h"
#include "toch/viz/grasp_view.h"

namespace toch::app {
namespace {

struct DemoArgs {
  std::string out = "demo_out";
  int frames = 60;
  int num_points = 2000;
  std::string weights = "models/streaming/weights.pt";
  std::uint64_t seed = 7;
  int pictures = 4;
};

/// Where the figures and the summary of `RunRefineDemo` go.
struct DemoOutputs {
  std::vector<std::filesystem::path> images;
  std::filesystem::path summary;
};

/// The frames of `[begin, end)` to picture: `count` of them, evenly spread.
std::vector<int> PicturedFrames(std::int64_t begin, std::int64_t end, int count) {
  std::vector<int> frames;
  const double step = static_cast<double>(end - begin) / count;
  for (int k = 0; k < count; ++k) {
    const auto t = static_cast<int>(begin + static_cast<std::int64_t>((k + 0.5) * step));
    if (frames.empty() || t != frames.back()) frames.push_back(t);
  }
  return frames;
}

std::string Fixed(std::optional<double> v, const char* format = "%.2f") {
  if (!v) return "n/a";
  char text[32];
  std::snprintf(text, sizeof(text), format, *v);
  return text;
}

nlohmann::json Json(std::optional<double> v) { return v ? nlohmann::json(*v) : nlohmann::json(); }

/// "refined", or what went out instead ("refined - degraded (budget_exhausted)": the tracker's
/// frame).
std::string RefinedTitle(const std::string& status) {
  return status == "refined" ? status : "refined - " + status;
}

/// One hand of a pictured frame: its panel, captioned with the frame's metrics.
GraspPanel Panel(const std::string& title, const replay::FrameScore& s, const Faces& faces,
                 const RayScene& object, const SurfaceSamples& samples, bool truth) {
  GraspPanel p;
  p.title = title;
  p.hand.vertices = s.vertices_in_object;
  p.hand.faces = faces;
  p.penetrating.resize(static_cast<std::size_t>(s.vertices_in_object.rows()));
  for (Eigen::Index i = 0; i < s.vertices_in_object.rows(); ++i) {
    p.penetrating[static_cast<std::size_t>(i)] =
        object.Contains(s.vertices_in_object.row(i).transpose());
  }
  const auto n = std::count(s.contact.begin(), s.contact.end(), uint8_t{1});
  p.contacts.resize(n, 3);
  Eigen::Index k = 0;
  for (std::size_t i = 0; i < s.contact.size(); ++i) {
    if (s.contact[i] != 0) p.contacts.row(k++) = samples.points.row(static_cast<Eigen::Index>(i));
  }
  if (truth) {
    p.caption = {std::to_string(n) + " object points in contact",
                 "IV " + Fixed(s.iv_cm3) + " cm3   pen " + Fixed(s.pen_mm, "%.1f") + " mm"};
  } else {
    p.caption = {
        "MPJPE " + Fixed(s.mpjpe_mm, "%.1f") + " mm   C-IoU " + Fixed(s.ciou_pct, "%.0f") + "%",
        "IV " + Fixed(s.iv_cm3) + " cm3   pen " + Fixed(s.pen_mm, "%.1f") + " mm"};
  }
  return p;
}

/// The refiner on a tracked grasp: a synthetic mug grasp of a test family (never seen in
/// training), with the balanced noise B, refined frame by frame with the streaming model, in
/// process. The raw and the refined hands are scored against the ground truth as `toch eval`
/// scores them (replay::SequenceScorer), and pictured.
DemoOutputs RunRefineDemo(const DemoArgs& a, const HandModel& model, const RayDevice& device) {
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
  const Mesh& mesh = target.object().mesh;

  filter::ObjectLibrary objects;
  objects.Add(target.object().id, mesh, a.num_points, 0);
  filter::RefinerOptions options;
  options.streaming_weights = a.weights;
  filter::Refiner refiner(model, device, objects, options);

  std::vector<HandParams> raw_hands, refined_hands;
  std::vector<std::string> refined_status;
  filter::StageLatencies latencies;
  std::map<std::string, int> statuses;
  bool budget_exhausted = false;
  ProgressBar progress("refine", static_cast<long>(noisy.size()));
  for (const transports::FrameMsg& m : noisy) {
    const filter::RefinedFrame out = refiner.Push(ToStreamFrame(m)).at(0);
    ++statuses[filter::StatusLabel(out)];
    budget_exhausted = budget_exhausted || (out.status == filter::FrameStatus::kDegraded &&
                                            out.fit_status == FitStatus::kBudgetExhausted);
    latencies.Add(out.times);
    raw_hands.push_back(m.hand);
    refined_hands.push_back(out.hand);
    refined_status.push_back(filter::StatusLabel(out));
    progress.Advance(1);
  }
  progress.Finish();

  const std::vector<int> pictured =
      PicturedFrames(clean->phase_starts[static_cast<int>(replay::Phase::kHold)],
                     clean->phase_starts[static_cast<int>(replay::Phase::kRelease)], a.pictures);
  ProgressBar drawing("score", 2 + static_cast<long>(pictured.size()) + 2);
  replay::SequenceScorer scorer(model, device, mesh, clean->frames);
  const replay::SequenceScores raw = scorer.Score(raw_hands);
  drawing.Advance(1);
  const replay::SequenceScores refined = scorer.Score(refined_hands);
  drawing.Advance(1);

  const std::filesystem::path out(a.out);
  DemoOutputs written;
  const std::string grasp_name = std::string(replay::GraspTypeName(clean->grasp)) + " grasp (" +
                                 (clean->side == Side::kLeft ? "left" : "right") + " hand) of " +
                                 target.object().id;
  const RayScene object_scene(device, mesh);
  const Faces faces = model.Template(clean->side).faces;
  std::vector<GraspRow> rows;
  for (int t : pictured) {
    const replay::FrameScore r = scorer.ScoreFrame(raw_hands[static_cast<std::size_t>(t)], t, true);
    const replay::FrameScore f =
        scorer.ScoreFrame(refined_hands[static_cast<std::size_t>(t)], t, true);
    const replay::FrameScore g =
        scorer.ScoreFrame(clean->frames[static_cast<std::size_t>(t)].hand, t, true);
    GraspRow row;
    row.label = "frame " + std::to_string(t);
    Mesh truth_hand;
    truth_hand.vertices = g.vertices_in_object;
    truth_hand.faces = faces;
    row.camera = viz::GraspCameras(mesh, truth_hand, Vec3d::UnitZ(), GraspPanelAspect(), 1).at(0);
    row.panels.push_back(
        Panel("raw (tracked, noise B)", r, faces, object_scene, scorer.samples(), false));
    row.panels.push_back(Panel(RefinedTitle(refined_status[static_cast<std::size_t>(t)]), f, faces,
                               object_scene, scorer.samples(), false));
    row.panels.push_back(Panel("ground truth", g, faces, object_scene, scorer.samples(), true));
    rows.push_back(std::move(row));
    drawing.Advance(1);
  }
  written.images.push_back(out / "grasp_frames.png");
  WriteGraspFigure(written.images.back(),
                   "toch demo: the " + grasp_name + " in the hold, object frame", mesh, rows);

  if (scorer.showcase_frame()) {
    const int t = *scorer.showcase_frame();
    const std::vector<uint8_t>& truth = scorer.showcase_clean_contact();
    const auto title = [&](const std::string& name, const std::vector<uint8_t>& contact) {
      return name + ", C-IoU " + Fixed(ContactIouPercent(contact, truth), "%.0f") + "%";
    };
    written.images.push_back(out / "contact_map.png");
    WriteContactFigure(written.images.back(),
                       "toch demo: the object's contact map at frame " + std::to_string(t) +
                           " (the frame with the most true contact)",
                       mesh, scorer.samples(), truth,
                       {{title("raw", raw.showcase_contact), raw.showcase_contact},
                        {title(RefinedTitle(refined_status[static_cast<std::size_t>(t)]),
                               refined.showcase_contact),
                         refined.showcase_contact},
                        {"ground truth", truth}});
  }
  drawing.Advance(1);
  written.images.push_back(out / "latency_cdf.png");
  WriteLatencyFigure(written.images.back(),
                     "toch demo: refiner latency per frame, in process (" +
                         std::to_string(noisy.size()) + " frames)",
                     latencies);
  drawing.Advance(1);
  drawing.Finish();

  // The summary.
  std::printf("refine: %zu frames of a %s, noise B\n", noisy.size(), grasp_name.c_str());
  std::printf("refine: quality against the ground truth (as `toch eval` scores it)\n");
  std::printf("refine:   %-8s %9s %9s %9s %9s\n", "hand", "MPJPE mm", "IV cm3", "C-IoU %",
              "pen mm");
  nlohmann::json summary;
  summary["sequence"] = {{"frames", noisy.size()},
                         {"object", target.object().id},
                         {"grasp", replay::GraspTypeName(clean->grasp)},
                         {"side", clean->side == Side::kLeft ? "left" : "right"},
                         {"noise", "B"},
                         {"seed", a.seed}};
  for (const auto& [name, s] : {std::pair{"raw", &raw}, {"refined", &refined}}) {
    std::printf("refine:   %-8s %9s %9s %9s %9s\n", name, Fixed(s->mpjpe_mm.mean()).c_str(),
                Fixed(s->iv_cm3.mean()).c_str(), Fixed(s->ciou_pct.mean()).c_str(),
                Fixed(s->pen_mm.mean()).c_str());
    summary["quality"][name] = {{"mpjpe_mm", Json(s->mpjpe_mm.mean())},
                                {"iv_cm3", Json(s->iv_cm3.mean())},
                                {"ciou_pct", Json(s->ciou_pct.mean())},
                                {"pen_mm", Json(s->pen_mm.mean())}};
  }
  std::printf("refine: latency per frame in process, ms\n");
  std::printf("refine:   %-8s %9s %9s %9s\n", "stage", "p50", "p99", "frames");
  for (const auto& [name, samples] : latencies.stages()) {
    const filter::LatencySummary l = filter::SummariseLatency(*samples);
    std::printf("refine:   %-8s %9.2f %9.2f %9zu\n", name, l.p50_ms, l.p99_ms, l.count);
    summary["latency_ms"][name] = {{"p50", l.p50_ms}, {"p99", l.p99_ms}, {"frames", l.count}};
  }
  for (const auto& [status, count] : statuses) {
    std::printf("refine: %d %s %s\n", count, count == 1 ? "frame" : "frames", status.c_str());
  }
  summary["statuses"] = statuses;
  if (budget_exhausted) {
    std::printf(
        "refine: budget_exhausted: each such fit ran past its %.0f ms budget, and its frame went "
        "out as the tracker's (the demo runs the library's defaults; `toch refine` reads it from "
        "fitter.time_budget_ms in its config, configs/live.yaml)\n",
        1e3 * options.fitter.time_budget_s);
  }
  for (const std::filesystem::path& p : written.images) summary["images"].push_back(p.string());
  written.summary = out / "summary.json";
  std::ofstream file(written.summary);
  file << summary.dump(2) << "\n";
  if (!file) {
    throw std::runtime_error("cannot write '" + written.summary.string() + "'");
  }
  return written;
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
  const DemoOutputs outputs = RunRefineDemo(a, model, device);
  for (const std::filesystem::path& p : outputs.images) std::printf("demo: wrote %s\n", p.c_str());
  std::printf("demo: wrote %s\n", outputs.summary.c_str());
}

}  // namespace

void RegisterDemoCommand(CLI::App& app) {
  auto args = std::make_shared<DemoArgs>();
  auto* cmd = app.add_subcommand(
      "demo",
      "Run the embedded default: fields of the default hand approaching a sphere, then the "
      "refiner on a noisy tracked grasp, scored against its ground truth; writes pictures "
      "(grasp_frames.png, contact_map.png, latency_cdf.png) and summary.json under --out.");
  cmd->add_option("--out", args->out, "output folder")->capture_default_str();
  cmd->add_option("--frames", args->frames, "frames of the hand's approach to the sphere")
      ->capture_default_str()
      ->check(CLI::Range(2, 100000));
  cmd->add_option("--num-points", args->num_points, "object samples per frame")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--weights", args->weights, "the streaming model")->capture_default_str();
  cmd->add_option("--seed", args->seed, "seed of the demo's mug, grasp and noise")
      ->capture_default_str();
  cmd->add_option("--pictures", args->pictures,
                  "frames of the hold pictured in grasp_frames.png (one row each)")
      ->capture_default_str()
      ->check(CLI::Range(1, 12));
  cmd->callback([args] { RunDemo(*args); });
}

}  // namespace toch::app
