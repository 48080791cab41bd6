#include <iostream>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "commands.h"
#include "config.h"
#include "hand_options.h"
#include "progress.h"
#include "toch/replay/dataset.h"
#include "toch/replay/grasp_pictures.h"
#include "toch/replay/synth_report.h"
#include "toch/viz/grasp_sheet.h"

namespace toch::app {
namespace {

struct SynthArgs {
  std::string config;
  std::string out;
  std::optional<std::uint64_t> seed;
  std::vector<std::string> object_meshes;
  std::optional<int> threads;
  HandPaths hand;
  std::optional<std::string> render;
};

/// Grasps pictured per type by `--render`, and how many of them (with views of how many pixels)
/// the sheet shows.
constexpr int kRenderedPerType = 3;
constexpr int kViewPx = 240;
constexpr int kSheetPerType = 2;
constexpr int kSheetViewPx = 150;

void ReadSplit(ConfigNode node, replay::SplitOptions& split) {
  node.Get("num_sequences", split.num_sequences);
  node.Get("objects_per_family", split.objects_per_family);
  node.Get("families", split.families);
  node.RejectUnknownKeys();
}

void ReadNoiseSet(ConfigNode node, replay::NoiseSet& set) {
  node.Get("trans_sigma_m", set.trans_sigma_m);
  node.Get("articulation_sigma_rad", set.articulation_sigma_rad);
  node.Get("global_orient_sigma_rad", set.global_orient_sigma_rad);
  node.Get("drift_trans_sigma_m", set.drift_trans_sigma_m);
  node.Get("drift_articulation_sigma_rad", set.drift_articulation_sigma_rad);
  node.Get("drift_global_orient_sigma_rad", set.drift_global_orient_sigma_rad);
  node.Get("drift_time_constant_s", set.drift_time_constant_s);
  node.Get("burst_rate_hz", set.burst_rate_hz);
  node.Get("burst_duration_s", set.burst_duration_s);
  node.Get("burst_trans_sigma_m", set.burst_trans_sigma_m);
  node.Get("burst_articulation_sigma_rad", set.burst_articulation_sigma_rad);
  node.Get("dropout_rate_hz", set.dropout_rate_hz);
  node.Get("min_dropout_frames", set.min_dropout_frames);
  node.Get("max_dropout_frames", set.max_dropout_frames);
  node.RejectUnknownKeys();
}

void ReadGraspTypes(ConfigNode node,
                    std::array<replay::GraspTypeOptions, replay::kNumGraspTypes>& types) {
  for (replay::GraspType type : replay::AllGraspTypes()) {
    ConfigNode t = node.Child(replay::GraspTypeName(type));
    replay::GraspTypeOptions& g = types[static_cast<std::size_t>(type)];
    t.Get("weight", g.weight);
    t.Get("min_thickness_m", g.min_thickness_m);
    t.Get("max_thickness_m", g.max_thickness_m);
    t.RejectUnknownKeys();
  }
  node.RejectUnknownKeys();
}

void ReadPlanner(ConfigNode node, replay::GraspPlanner::Options& planner) {
  node.Get("step_penetration_m", planner.step_penetration_m);
  node.Get("refine_rounds", planner.refine_rounds);
  node.Get("refine_iterations", planner.refine_iterations);
  ConfigNode a = node.Child("acceptance");
  replay::GraspQualityOptions& q = planner.quality;
  a.Get("contact_distance_m", q.contact_distance_m);
  a.Get("max_contacts_per_part", q.max_contacts_per_part);
  a.Get("max_penetration_m", q.max_penetration_m);
  a.Get("max_self_penetration_m", q.max_self_penetration_m);
  a.Get("friction", q.force_closure.friction);
  a.Get("cone_edges", q.force_closure.cone_edges);
  a.Get("torsion_radius_m", q.force_closure.torsion_radius_m);
  a.Get("force_closure_margin", q.force_closure.margin);
  a.RejectUnknownKeys();
  node.RejectUnknownKeys();
}

/// Reads the noise sets: the standard six with their sigmas from the config, the `sets` kept.
std::vector<replay::NoiseSet> ReadNoise(ConfigNode node) {
  double t_low = 0.01, t_high = 0.02, b_orient = 0.05;
  double r_low = replay::kRLowArticulationSigmaRad, r_high = replay::kRHighArticulationSigmaRad;
  node.Get("t_low_sigma_m", t_low);
  node.Get("t_high_sigma_m", t_high);
  node.Get("r_low_sigma_rad", r_low);
  node.Get("r_high_sigma_rad", r_high);
  node.Get("b_global_orient_sigma_rad", b_orient);
  std::vector<replay::NoiseSet> all = replay::StandardNoiseSets(r_low, r_high);
  for (replay::NoiseSet& set : all) {
    if (set.name == "T0.01") set.trans_sigma_m = t_low;
    if (set.name == "T0.02") set.trans_sigma_m = t_high;
    if (set.name == "B") {
      set.trans_sigma_m = t_low;
      set.global_orient_sigma_rad = b_orient;
    }
    if (set.name == "tracker") ReadNoiseSet(node.Child("tracker"), set);
  }
  std::vector<std::string> names;
  for (const replay::NoiseSet& set : all) names.push_back(set.name);
  node.Get("sets", names);
  std::vector<replay::NoiseSet> kept;
  for (const std::string& name : names) {
    bool known = false;
    for (const replay::NoiseSet& set : all) {
      if (set.name == name) {
        kept.push_back(set);
        known = true;
      }
    }
    if (!known) {
      throw node.Error("sets", "unknown noise set '" + name +
                                   "' (known: T0.01, T0.02, R-low, R-high, B, tracker)");
    }
  }
  node.RejectUnknownKeys();
  return kept;
}

replay::DatasetOptions ReadOptions(const std::string& path, HandPaths& hand) {
  ConfigNode root = ConfigNode::Load(path);
  replay::DatasetOptions o;
  root.Get("seed", o.seed);
  root.Get("num_threads", o.num_threads);
  root.Get("mpjpe_frame_stride", o.mpjpe_frame_stride);
  {
    ConfigNode s = root.Child("sequence");
    replay::SequenceSynthesizer::Options& q = o.sequence;
    s.Get("fps", q.fps);
    s.Get("min_duration_s", q.min_duration_s);
    s.Get("max_duration_s", q.max_duration_s);
    s.Get("min_approach_distance_m", q.min_approach_distance_m);
    s.Get("max_approach_distance_m", q.max_approach_distance_m);
    s.Get("left_hand_probability", q.left_hand_probability);
    s.Get("max_abs_beta", q.max_abs_beta);
    s.Get("max_approach_tilt_rad", q.max_approach_tilt_rad);
    s.Get("min_lift_m", q.min_lift_m);
    s.Get("max_lift_m", q.max_lift_m);
    s.Get("max_hold_rotation_rad", q.max_hold_rotation_rad);
    s.Get("max_hold_translation_m", q.max_hold_translation_m);
    s.Get("max_attempts", q.max_attempts);
    s.Get("regrasp_probability", q.regrasp_probability);
    ReadGraspTypes(s.Child("grasps"), q.grasp_types);
    ReadPlanner(s.Child("planner"), q.planner);
    s.RejectUnknownKeys();
  }
  {
    ConfigNode splits = root.Child("splits");
    ReadSplit(splits.Child("train"), o.train);
    ReadSplit(splits.Child("val"), o.val);
    ReadSplit(splits.Child("test"), o.test);
    splits.RejectUnknownKeys();
  }
  root.Get("user_mesh_split", o.user_mesh_split);
  o.noise_sets = ReadNoise(root.Child("noise"));
  hand = ReadHandSection(root);
  root.RejectUnknownKeys();
  return o;
}

void WritePng(const std::filesystem::path& path, const cv::Mat& image) {
  if (!cv::imwrite(path.string(), image, {cv::IMWRITE_PNG_COMPRESSION, 9})) {
    throw std::runtime_error(path.string() + ": cannot write the picture");
  }
}

/// Pictures of the first `kRenderedPerType` grasps of each type (replay/grasp_pictures.h), two
/// views each with the contacts marked, and `sheet.png` with one row per type (its first
/// `kSheetPerType`, smaller).
void RenderGrasps(const replay::DatasetSummary& summary, const HandModel& model,
                  const std::filesystem::path& data, const std::filesystem::path& dir) {
  std::filesystem::create_directories(dir);
  std::vector<std::vector<cv::Mat>> rows;
  std::optional<replay::GraspType> row_type;
  for (const replay::GraspPicture& p :
       replay::SelectGraspPictures(summary, model, data, kRenderedPerType)) {
    WritePng(dir / (p.name + ".png"), viz::RenderGraspPanel(p.object, p.hand, p.contacts,
                                                            Vec3d::UnitZ(), p.caption, kViewPx));
    if (p.type != row_type) {
      rows.emplace_back();
      row_type = p.type;
    }
    if (static_cast<int>(rows.back().size()) < kSheetPerType) {
      rows.back().push_back(viz::RenderGraspPanel(p.object, p.hand, p.contacts, Vec3d::UnitZ(),
                                                  p.caption, kSheetViewPx));
    }
  }
  if (rows.empty()) return;
  WritePng(dir / "sheet.png", viz::TileRows(rows));
  std::cout << "wrote the grasp pictures and sheet.png to " << dir.string() << "\n";
}

void RunSynth(const SynthArgs& a) {
  HandPaths config_hand;
  replay::DatasetOptions options = ReadOptions(a.config, config_hand);
  const HandSet hands = LoadHands(a.hand, config_hand);
  if (a.seed) options.seed = *a.seed;
  if (a.threads) options.num_threads = *a.threads;
  for (const std::string& mesh : a.object_meshes) options.user_meshes.emplace_back(mesh);
  if (const Status s = options.Validate(); !s.ok()) {
    throw std::runtime_error(a.config + ": " + s.message());
  }
  const int total =
      options.train.num_sequences + options.val.num_sequences + options.test.num_sequences;
  ProgressBar progress("synth", total);
  const replay::DatasetSummary summary = replay::GenerateDataset(
      options, hands.right(), a.out, [&](int, int) { progress.Advance(); });
  progress.Finish();
  std::int64_t frames = 0;
  for (const auto& [name, split] : summary.splits) {
    std::cout << name << ": " << split.num_sequences << " sequences, " << split.num_frames
              << " frames, " << split.object_ids.size() << " objects\n";
    frames += split.num_frames;
  }
  std::cout << "raw MPJPE (mm):";
  for (const auto& [name, mpjpe] : summary.raw_mpjpe_mm) std::cout << " " << name << " " << mpjpe;
  std::cout << "\n\n" << replay::GraspReportMarkdown(summary.grasps);
  std::cout << "wrote synth_report.json and synth_report.md to " << a.out << "\n";
  if (a.render) RenderGrasps(summary, hands.right(), a.out, *a.render);
  std::cout << "wrote " << summary.num_recordings << " recordings to " << a.out << " in "
            << summary.elapsed_s << " s (" << frames / summary.elapsed_s
            << " clean frames/s, every noise set written)\n";
}

}  // namespace

void RegisterSynthCommand(CLI::App& app) {
  auto args = std::make_shared<SynthArgs>();
  auto* cmd = app.add_subcommand(
      "synth",
      "Synthesise a hand-object dataset: procedural objects, clean grasp sequences and every "
      "noise set, as .tochrec recordings with a manifest.json.");
  cmd->add_option("--config", args->config, "YAML config (configs/synth.yaml documents each key)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--out", args->out, "output folder (created; existing files are overwritten)")
      ->required();
  cmd->add_option("--seed", args->seed, "dataset seed (overrides the config's `seed`)");
  cmd->add_option("--object-mesh", args->object_meshes,
                  "a closed object mesh in metres (.obj/.ply), added to the split "
                  "`user_mesh_split` (default test); repeatable")
      ->check(CLI::ExistingFile);
  cmd->add_option("--threads", args->threads, "worker threads (overrides `num_threads`; 0: all)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--render", args->render,
                  "write pictures of a few grasps of each type (two views, contacts marked) and "
                  "a sheet.png of them to this folder");
  AddHandOptions(*cmd, args->hand, /*with_left=*/false);
  cmd->callback([args] { RunSynth(*args); });
}

}  // namespace toch::app
