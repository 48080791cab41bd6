#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <thread>

#include "child_process.h"
#include "cli_util.h"
#include "commands.h"
#include "demo_figures.h"
#include "hand_options.h"
#include "progress.h"
#include "toch/service/wire.h"
#include "toch/core/metrics.h"
#include "toch/core/primitives.h"
#include "toch/filter/latency.h"
#include "toch/replay/capture.h"
#include "toch/replay/evaluation.h"
#include "toch/replay/noise.h"
#include "toch/replay/objects.h"
#include "toch/replay/recording.h"
#include "toch/replay/synth.h"
#include "toch/transports/codec.h"
#include "toch/viz/grasp_view.h"

namespace toch::app {
namespace {

struct DemoArgs {
  std::string out = "demo_out";
  int frames = 60;
  int num_points = 2000;
  std::string weights = "models/streaming/weights.pt";
  std::string config = "configs/live.yaml";
  std::uint64_t seed = 7;
  int pictures = 4;
  HandPaths hand;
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

/// "refined", or what went out instead ("refined - degraded": the tracker's frame).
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

/// The captures of one run of the product's path over loopback ZeroMQ.
struct WireRun {
  /// The tracker's frames as `toch refine` was sent them (`frame` topic).
  replay::Capture frames;
  /// What `toch refine` published (`refined` topic).
  replay::Capture refined;
  std::string frames_endpoint, refined_endpoint;
};

/// Runs the product's path as separate processes of this executable over loopback ZeroMQ:
/// `toch replay` plays `recording` at its timing into `toch refine --config a.config` (endpoints
/// overridden to free ports, the object `object_spec` registered, exiting after `num_frames`
/// frames), while two `toch record`s capture the frames it is sent and the refined stream into
/// `dir`. Every child's output goes to a log in `dir`; a child that fails stops the run with its
/// log's end, and the others are killed.
WireRun RunOverLoopback(const DemoArgs& a, const std::filesystem::path& dir,
                        const std::filesystem::path& recording, const std::string& object_spec,
                        std::size_t num_frames, double fps) {
  const int frames_port = FreeLoopbackPort();
  int refined_port = FreeLoopbackPort();
  while (refined_port == frames_port) refined_port = FreeLoopbackPort();
  WireRun run;
  run.frames_endpoint = "tcp://127.0.0.1:" + std::to_string(frames_port);
  run.refined_endpoint = "tcp://127.0.0.1:" + std::to_string(refined_port);
  const std::string n = std::to_string(num_frames);
  const std::filesystem::path frames_capture = dir / "frames.tochcap";
  const std::filesystem::path refined_capture = dir / "refined.tochcap";
  std::fprintf(stderr, "demo: toch refine on %s -> %s, toch record on both, toch replay %s\n",
               run.frames_endpoint.c_str(), run.refined_endpoint.c_str(), recording.c_str());
  ChildProcess record_frames("toch record (frames)",
                             {"record", "--sub", run.frames_endpoint, "--out",
                              frames_capture.string(), "--topics", "frame", "--max-messages", n},
                             dir / "record_frames.log");
  ChildProcess record_refined(
      "toch record (refined)",
      {"record", "--sub", run.refined_endpoint, "--out", refined_capture.string(), "--topics",
       "refined", "--max-messages", n},
      dir / "record_refined.log");
  std::vector<std::string> refine_args = {
      "refine",  "--config", a.config, "--weights", a.weights, "--input", run.frames_endpoint,
      "--output", run.refined_endpoint, "--object", object_spec, "--max-frames", n,
      "--idle-exit-s", "10"};
  if (!a.hand.model.empty()) refine_args.insert(refine_args.end(), {"--hand", a.hand.model});
  if (!a.hand.left_model.empty()) {
    refine_args.insert(refine_args.end(), {"--hand-left", a.hand.left_model});
  }
  ChildProcess refine("toch refine", refine_args, dir / "refine.log");
  WaitUntilListening(refine, refined_port, std::chrono::seconds(120));
  std::fprintf(stderr, "demo: toch refine is serving; replaying %zu frames at %.0f fps\n",
               num_frames, fps);
  const auto play_time = std::chrono::milliseconds(static_cast<long>(1e3 * num_frames / fps));
  ChildProcess player("toch replay",
                      {"replay", recording.string(), "--pub", run.frames_endpoint, "--speed", "1",
                       "--wait-ms", "1500"},
                      dir / "replay.log");
  const auto within = [&](ChildProcess& child, std::chrono::milliseconds timeout) {
    if (!child.Wait(timeout)) {
      throw std::runtime_error(child.name() + " did not finish within " +
                               std::to_string(timeout.count() / 1000) +
                               " s; its log: " + child.log().string());
    }
  };
  within(player, 2 * play_time + std::chrono::seconds(60));
  within(refine, std::chrono::seconds(60));
  // A recorder that missed messages (it joined late) waits for more: stop it, and the count
  // check below names what is missing.
  for (ChildProcess* recorder : {&record_frames, &record_refined}) {
    if (!recorder->Wait(std::chrono::seconds(5))) recorder->Stop(std::chrono::seconds(10));
  }
  run.frames = replay::ReadCapture(frames_capture);
  run.refined = replay::ReadCapture(refined_capture);
  return run;
}

/// The refiner on a tracked grasp: a synthetic mug grasp of a test family (never seen in
/// training), with the balanced noise B, written as a recording and refined through the
/// product's path (`RunOverLoopback`). The raw hands sent and the refined hands received,
/// matched to the ground truth by `seq`, are scored as `toch eval` scores them
/// (replay::SequenceScorer), and pictured; the latencies are the refiner's per stage (`lat_ns`)
/// and end to end (the refined message's receipt after its frame's, both on this machine's
/// clock).
DemoOutputs RunRefineDemo(const DemoArgs& a, const HandSet& hands, const RayDevice& device) {
  if (!std::filesystem::is_regular_file(a.weights)) {
    throw std::runtime_error("the streaming model '" + a.weights +
                             "' is missing (run from the repository root, or pass --weights)");
  }
  if (!std::filesystem::is_regular_file(a.config)) {
    throw std::runtime_error("the live config '" + a.config +
                             "' is missing (run from the repository root, or pass --config)");
  }
  const replay::GraspTarget target(device, replay::MakeObject(replay::ObjectFamily::kMug, a.seed));
  replay::SequenceSynthesizer synthesizer(hands.right(), replay::SequenceSynthesizer::Options{});
  std::optional<replay::SyntheticSequence> clean;
  std::uint64_t seed = a.seed;
  for (; !clean; ++seed) clean = synthesizer.Generate(target, "demo", seed);
  const replay::NoiseSet noise = replay::StandardNoiseSet("B");
  constexpr double kFps = 30.0;
  const std::vector<transports::FrameMsg> noisy =
      replay::ApplyNoise(noise, clean->frames, kFps, a.seed);
  const Mesh& mesh = target.object().mesh;
  const std::string& object_id = target.object().id;

  const std::filesystem::path wire_dir = std::filesystem::path(a.out) / "wire";
  std::filesystem::create_directories(wire_dir);
  const std::filesystem::path mesh_path = wire_dir / (object_id + ".obj");
  WriteMesh(mesh_path, mesh);
  replay::Recording recording;
  recording.header.fps = kFps;
  recording.header.seed = seed - 1;
  recording.header.split = "test";
  recording.header.noise_set = noise.name;
  recording.header.object_id = object_id;
  recording.header.object_mesh = mesh_path.filename().string();
  recording.header.object_num_vertices = mesh.num_vertices();
  recording.header.object_num_faces = mesh.num_faces();
  recording.header.grasp = replay::GraspTypeName(clean->grasp);
  replay::DescribePhases(*clean, recording.header);
  recording.header.source = "toch demo: family=mug grasp=" + recording.header.grasp;
  recording.clean = clean->frames;
  recording.noisy = noisy;
  const std::filesystem::path recording_path =
      wire_dir / (std::string("grasp") + replay::kRecordingExtension);
  replay::WriteRecording(recording_path, recording);

  const WireRun run = RunOverLoopback(a, wire_dir, recording_path,
                                      object_id + "=" + mesh_path.string(), noisy.size(), kFps);

  // Match what came back to the frames by seq.
  std::map<std::uint64_t, std::size_t> frame_of_seq;
  for (std::size_t i = 0; i < clean->frames.size(); ++i) frame_of_seq[clean->frames[i].seq] = i;
  std::map<std::uint64_t, std::int64_t> sent_ns;
  for (const replay::CapturedMessage& m : run.frames.messages) {
    const transports::DecodeResult<transports::FrameMsg> frame = transports::DecodeFrame(m.payload);
    if (!frame) {
      throw std::runtime_error("a captured frame does not decode: " + frame.error().message);
    }
    sent_ns.emplace(frame.value().seq, m.recv_ns);
  }
  std::vector<std::optional<transports::RefinedMsg>> received(noisy.size());
  filter::StageLatencies latencies;
  std::vector<std::int64_t> end_to_end_ns;
  std::map<std::string, int> statuses;
  for (const replay::CapturedMessage& m : run.refined.messages) {
    transports::DecodeResult<transports::RefinedMsg> refined = transports::DecodeRefined(m.payload);
    if (!refined) {
      throw std::runtime_error("a refined message does not decode: " + refined.error().message);
    }
    const auto frame = frame_of_seq.find(refined.value().seq);
    if (frame == frame_of_seq.end()) {
      throw std::runtime_error("toch refine answered seq " + std::to_string(refined.value().seq) +
                               ", which the recording does not have");
    }
    const auto sent = sent_ns.find(refined.value().seq);
    if (sent != sent_ns.end()) end_to_end_ns.push_back(m.recv_ns - sent->second);
    latencies.Add(service::ToStageTimes(refined.value().latency));
    ++statuses[std::string(transports::RefineStatusName(refined.value().status))];
    received[frame->second] = std::move(refined).value();
  }
  const auto answered =
      std::count_if(received.begin(), received.end(), [](const auto& r) { return r.has_value(); });
  if (static_cast<std::size_t>(answered) != noisy.size()) {
    throw std::runtime_error("only " + std::to_string(answered) + " of " +
                             std::to_string(noisy.size()) + " frames came back refined (" +
                             std::to_string(run.frames.messages.size()) + " frames captured on " +
                             run.frames_endpoint + "); the logs are in " + wire_dir.string());
  }
  std::vector<HandParams> raw_hands, refined_hands;
  std::vector<std::string> refined_status;
  for (std::size_t i = 0; i < noisy.size(); ++i) {
    raw_hands.push_back(noisy[i].hand);
    refined_hands.push_back(received[i]->hand);
    refined_status.emplace_back(transports::RefineStatusName(received[i]->status));
  }

  const std::vector<int> pictured =
      PicturedFrames(*replay::PhaseStart(recording.header, replay::Phase::kHold),
                     *replay::PhaseStart(recording.header, replay::Phase::kRelease), a.pictures);
  ProgressBar drawing("score", 2 + static_cast<long>(pictured.size()) + 2);
  const HandModel& model = hands.For(clean->side);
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
                     "toch demo: latency per frame, toch refine over loopback ZeroMQ (" +
                         std::to_string(noisy.size()) + " frames)",
                     latencies, end_to_end_ns);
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
  summary["wire"] = {
      {"frames_endpoint", run.frames_endpoint},
      {"refined_endpoint", run.refined_endpoint},
      {"frames_captured", run.frames.messages.size()},
      {"refined_captured", run.refined.messages.size()},
      {"recording", recording_path.string()},
      {"captures",
       {(wire_dir / "frames.tochcap").string(), (wire_dir / "refined.tochcap").string()}}};
  for (const auto& [name, s] : {std::pair{"raw", &raw}, {"refined", &refined}}) {
    std::printf("refine:   %-8s %9s %9s %9s %9s\n", name, Fixed(s->mpjpe_mm.mean()).c_str(),
                Fixed(s->iv_cm3.mean()).c_str(), Fixed(s->ciou_pct.mean()).c_str(),
                Fixed(s->pen_mm.mean()).c_str());
    summary["quality"][name] = {{"mpjpe_mm", Json(s->mpjpe_mm.mean())},
                                {"iv_cm3", Json(s->iv_cm3.mean())},
                                {"ciou_pct", Json(s->ciou_pct.mean())},
                                {"pen_mm", Json(s->pen_mm.mean())}};
  }
  std::printf("refine: %zu frames sent by toch replay, %zu refined messages received over %s\n",
              run.frames.messages.size(), run.refined.messages.size(),
              run.refined_endpoint.c_str());
  std::printf(
      "refine: latency per frame, ms (stages: toch refine's lat_ns; end to end: refined "
      "receipt after the frame's)\n");
  std::printf("refine:   %-10s %9s %9s %9s\n", "stage", "p50", "p99", "frames");
  std::vector<std::pair<std::string, const std::vector<std::int64_t>*>> rows_ns;
  for (const auto& [name, samples] : latencies.stages()) rows_ns.emplace_back(name, samples);
  rows_ns.emplace_back("end_to_end", &end_to_end_ns);
  for (const auto& [name, samples] : rows_ns) {
    const filter::LatencySummary l = filter::SummariseLatency(*samples);
    std::printf("refine:   %-10s %9.2f %9.2f %9zu\n", name.c_str(), l.p50_ms, l.p99_ms, l.count);
    summary["latency_ms"][name] = {{"p50", l.p50_ms}, {"p99", l.p99_ms}, {"frames", l.count}};
  }
  for (const auto& [status, count] : statuses) {
    std::printf("refine: %d %s %s\n", count, count == 1 ? "frame" : "frames", status.c_str());
  }
  summary["statuses"] = statuses;
  if (statuses.count("degraded") != 0) {
    std::printf(
        "refine: degraded: the fit ran past its budget (fitter.work_budget_rows of %s) and the "
        "frame went out as its best point, or it diverged and the frame went out as the "
        "tracker's\n",
        a.config.c_str());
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
  const HandSet hands = LoadHands(a.hand);
  const HandModel& model = hands.right();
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
  const DemoOutputs outputs = RunRefineDemo(a, hands, device);
  for (const std::filesystem::path& p : outputs.images) std::printf("demo: wrote %s\n", p.c_str());
  std::printf("demo: wrote %s\n", outputs.summary.c_str());
}

}  // namespace

void RegisterDemoCommand(CLI::App& app) {
  auto args = std::make_shared<DemoArgs>();
  auto* cmd = app.add_subcommand(
      "demo",
      "Run the embedded default: fields of the default hand approaching a sphere, then a noisy "
      "tracked grasp replayed into toch refine over loopback ZeroMQ (toch replay, refine and "
      "record as child processes), scored against its ground truth; writes pictures "
      "(grasp_frames.png, contact_map.png, latency_cdf.png) and summary.json under --out.");
  cmd->add_option("--out", args->out, "output folder")->capture_default_str();
  cmd->add_option("--frames", args->frames, "frames of the hand's approach to the sphere")
      ->capture_default_str()
      ->check(CLI::Range(2, 100000));
  cmd->add_option("--num-points", args->num_points, "object samples per frame")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--weights", args->weights, "the streaming model")->capture_default_str();
  AddHandOptions(*cmd, args->hand);
  cmd->add_option("--config", args->config,
                  "the config of toch refine (its endpoints are replaced by free loopback ports)")
      ->capture_default_str();
  cmd->add_option("--seed", args->seed, "seed of the demo's mug, grasp and noise")
      ->capture_default_str();
  cmd->add_option("--pictures", args->pictures,
                  "frames of the hold pictured in grasp_frames.png (one row each)")
      ->capture_default_str()
      ->check(CLI::Range(1, 12));
  cmd->callback([args] { RunDemo(*args); });
}

}  // namespace toch::app
