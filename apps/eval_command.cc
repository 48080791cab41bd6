// `toch eval`: the quality benchmark (docs/EVAL.md). Every method runs on the same held-out
// sequences in one run and is scored against the clean stream (replay/evaluation.h):
//
//   raw       the noisy input as the tracker reported it;
//   one_euro  the One Euro filter on the hand parameters, tuned on the validation split by a grid
//             over min_cutoff, beta and the fingers' own cut-off (MPJPE objective);
//   stream    the online Refiner, lookahead 0, the streaming weights of the config;
//   offline   TOCH's offline refinement of the whole sequence (filter/offline.h).
//
// A method that cannot run (weights missing) is reported as missing with the reason.

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>

#include "cli_util.h"
#include "commands.h"
#include "config.h"
#include "eval_plots.h"
#include "eval_report.h"
#include "offline_config.h"
#include "progress.h"
#include "refiner_config.h"
#include "stream_frame.h"
#include "toch/core/mesh_repair.h"
#include "toch/filter/offline.h"
#include "toch/filter/one_euro.h"
#include "toch/filter/refiner.h"
#include "toch/replay/evaluation.h"
#include "toch/replay/recording.h"

namespace toch::app {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct EvalArgs {
  std::string data;
  std::vector<std::string> recordings;
  std::string split = "test";
  std::vector<std::string> sets;
  std::string json;
  std::string md;
  std::string plots;
  std::string config = "configs/eval.yaml";
  int max_sequences = 0;
  HandPaths hand;
};

/// configs/eval.yaml, every key documented there.
struct EvalConfig {
  RefinerConfig refiner;
  replay::SequenceScoreOptions score;
  std::vector<double> one_euro_min_cutoffs_hz = {0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0};
  std::vector<double> one_euro_betas = {0.0, 0.1, 1.0, 10.0, 100.0};
  std::vector<double> one_euro_articulation_min_cutoffs_hz = {0.0, 1.0, 2.0, 4.0, 8.0, 16.0};
  double one_euro_derivative_cutoff_hz = 1.0;
  bool one_euro_per_set = true;
  bool one_euro_shared_with_stream = true;
  std::string tune_split = "val";
  int tune_max_sequences = 10;
  /// The offline method's config (configs/offline.yaml); its weights are `model.offline`'s.
  std::string offline_config = "configs/offline.yaml";
  /// Read from `offline_config` when it exists.
  std::optional<OfflineConfig> offline;
};

/// Every point of the One Euro grid of `c`, min_cutoff_hz outermost, then beta, then the fingers'
/// cut-off.
std::vector<filter::OneEuroOptions> OneEuroGrid(const EvalConfig& c) {
  std::vector<filter::OneEuroOptions> grid;
  for (double min_cutoff : c.one_euro_min_cutoffs_hz) {
    for (double beta : c.one_euro_betas) {
      for (double articulation : c.one_euro_articulation_min_cutoffs_hz) {
        grid.push_back({min_cutoff, beta, c.one_euro_derivative_cutoff_hz, articulation});
      }
    }
  }
  return grid;
}

EvalConfig LoadEvalConfig(const std::string& path) {
  EvalConfig c;
  ConfigNode root = ConfigNode::Load(path);
  c.refiner = LoadRefinerConfig(root, path);
  if (c.refiner.options.lookahead != 0) {
    throw root.Child("refiner").Error("lookahead", "must be 0: `stream` is the causal refiner");
  }

  ConfigNode metrics = root.Child("metrics");
  metrics.Get("iv_frame_stride", c.score.iv_frame_stride);
  double voxel_mm = 1e3 * c.score.iv.voxel_size_m;
  metrics.Get("iv_voxel_mm", voxel_mm);
  c.score.iv.voxel_size_m = 1e-3 * voxel_mm;
  double contact_mm = 1e3 * c.score.contact.max_distance_m;
  metrics.Get("contact_distance_mm", contact_mm);
  c.score.contact.max_distance_m = 1e-3 * contact_mm;
  metrics.Get("contact_points", c.score.num_contact_points);
  metrics.RejectUnknownKeys();
  root.Get("seed", c.score.sample_seed);
  c.score.field = c.refiner.options.field;
  if (Status s = c.score.Validate(); !s.ok()) throw ConfigError(path + ": " + s.message());

  ConfigNode one_euro = root.Child("one_euro");
  one_euro.Get("min_cutoff_hz", c.one_euro_min_cutoffs_hz);
  one_euro.Get("beta", c.one_euro_betas);
  one_euro.Get("articulation_min_cutoff_hz", c.one_euro_articulation_min_cutoffs_hz);
  one_euro.Get("derivative_cutoff_hz", c.one_euro_derivative_cutoff_hz);
  one_euro.Get("per_set", c.one_euro_per_set);
  one_euro.Get("shared_with_stream", c.one_euro_shared_with_stream);
  one_euro.Get("tune_split", c.tune_split);
  one_euro.Get("tune_max_sequences", c.tune_max_sequences);
  one_euro.RejectUnknownKeys();
  if (c.one_euro_min_cutoffs_hz.empty()) throw one_euro.Error("min_cutoff_hz", "is empty");
  if (c.one_euro_betas.empty()) throw one_euro.Error("beta", "is empty");
  if (c.one_euro_articulation_min_cutoffs_hz.empty()) {
    throw one_euro.Error("articulation_min_cutoff_hz", "is empty");
  }
  if (c.tune_max_sequences < 0) throw one_euro.Error("tune_max_sequences", "must be >= 0");
  for (const filter::OneEuroOptions& o : OneEuroGrid(c)) {
    if (Status s = o.Validate(); !s.ok()) throw ConfigError(path + ": one_euro: " + s.message());
  }

  ConfigNode offline = root.Child("offline");
  offline.Get("config", c.offline_config);
  offline.RejectUnknownKeys();
  if (fs::is_regular_file(c.offline_config)) {
    c.offline = LoadOfflineConfig(c.offline_config);
    c.offline->options.weights = c.refiner.options.offline_weights;
  }

  root.RejectUnknownKeys();
  return c;
}

/// A recording to score and the dataset root its object mesh is relative to.
struct SequenceRef {
  std::string set;
  fs::path path;
  fs::path root;
};

std::vector<fs::path> RecordingsIn(const fs::path& dir, int max_count) {
  std::vector<fs::path> out;
  if (!fs::is_directory(dir)) return out;
  for (const fs::directory_entry& e : fs::directory_iterator(dir)) {
    if (e.is_regular_file() && e.path().extension() == replay::kRecordingExtension) {
      out.push_back(e.path());
    }
  }
  std::sort(out.begin(), out.end());
  if (max_count > 0 && static_cast<int>(out.size()) > max_count) out.resize(max_count);
  return out;
}

/// The dataset root of a recording made outside `--data`: the nearest of its parent folders
/// (`<root>/<split>/<set>/x.tochrec` first) that holds the header's object mesh.
fs::path FindRoot(const fs::path& recording, const std::string& object_mesh) {
  fs::path dir = fs::absolute(recording).parent_path();
  for (int up = 0; up < 4 && !dir.empty(); ++up, dir = dir.parent_path()) {
    if (fs::is_regular_file(dir / object_mesh)) return dir;
    if (dir == dir.parent_path()) break;
  }
  throw std::runtime_error(recording.string() + ": its object mesh '" + object_mesh +
                           "' is in none of the recording's parent folders");
}

std::vector<HandParams> RunOneEuro(const std::vector<transports::FrameMsg>& noisy,
                                   const filter::OneEuroOptions& options) {
  filter::HandOneEuroFilter one_euro(options);
  std::vector<HandParams> out;
  out.reserve(noisy.size());
  for (const transports::FrameMsg& f : noisy) out.push_back(one_euro.Filter(f.hand, f.t_ns));
  return out;
}

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

/// Tunes the One Euro filter on the validation recordings of `sets` by the grid of `config`: the
/// parameters with the lowest MPJPE over every frame of them.
OneEuroChoice TuneOneEuro(const HandSet& models, const EvalConfig& config,
                          const std::vector<fs::path>& recordings, const std::string& source) {
  OneEuroChoice best;
  best.source = source;
  struct Val {
    std::vector<transports::FrameMsg> noisy;
    std::vector<PosedHand> clean;
  };
  std::vector<Val> val;
  for (const fs::path& path : recordings) {
    replay::Recording r = replay::ReadRecording(path);
    Val v;
    for (const transports::FrameMsg& f : r.clean) {
      v.clean.push_back(models.For(f.hand.side).Pose(f.hand));
    }
    v.noisy = std::move(r.noisy);
    val.push_back(std::move(v));
  }
  double best_mpjpe = std::numeric_limits<double>::infinity();
  for (const filter::OneEuroOptions& options : OneEuroGrid(config)) {
    double sum = 0.0;
    std::int64_t count = 0;
    for (const Val& v : val) {
      const std::vector<HandParams> hands = RunOneEuro(v.noisy, options);
      for (std::size_t t = 0; t < hands.size(); ++t) {
        sum += MpjpeMm(models.For(hands[t].side).Pose(hands[t]).keypoints, v.clean[t].keypoints);
        ++count;
      }
    }
    const double mpjpe = sum / static_cast<double>(std::max<std::int64_t>(count, 1));
    if (mpjpe < best_mpjpe) {
      best_mpjpe = mpjpe;
      best.options = options;
      best.val_mpjpe_mm = mpjpe;
    }
  }
  return best;
}

/// Runs the methods on one recording and scores them; `report` accumulates.
class Evaluator {
 public:
  Evaluator(const EvalConfig& config, EvalReport& report, const HandSet& hands)
      : config_(config), report_(report), hands_(hands) {
    const filter::RefinerOptions& r = config.refiner.options;
    if (auto reason = MissingWeightsReason(r.streaming_weights, "model.streaming")) {
      stream_missing_ = *reason;
    }
    if (!config.offline) {
      offline_missing_ =
          "the offline config '" + config.offline_config + "' does not exist (key offline.config)";
    } else if (auto reason =
                   MissingWeightsReason(config.offline->options.weights, "model.offline")) {
      offline_missing_ = *reason;
    } else {
      try {
        offline_ =
            std::make_unique<filter::OfflineRefiner>(hands_, device_, config.offline->options);
      } catch (const std::exception& e) {
        offline_missing_ = e.what();
      }
    }
  }

  const HandSet& hands() const { return hands_; }
  const std::string& stream_missing() const { return stream_missing_; }
  const std::string& offline_missing() const { return offline_missing_; }

  void Evaluate(const SequenceRef& ref) {
    const replay::Recording rec = replay::ReadRecording(ref.path);
    const Mesh& mesh = ObjectMesh(ref, rec.header);
    if (objects_.Find(rec.header.object_id) == nullptr) {
      objects_.Add(rec.header.object_id, mesh, config_.refiner.num_points,
                   config_.refiner.sample_seed);
    }
    const Side side = rec.clean.empty() ? Side::kRight : rec.clean.front().hand.side;
    replay::SequenceScorer scorer(hands_.For(side), device_, mesh, rec.clean, config_.score);
    SequenceRow row;
    row.set = ref.set;
    row.name = ref.path.stem().string();
    auto& methods = report_.results[ref.set];
    for (const std::string& method : EvalMethods()) {
      MethodResult& result = methods[method];
      if (!result.missing.empty()) continue;
      const auto start = Clock::now();
      const std::vector<HandParams> hands = Run(method, ref.set, rec, mesh, result);
      result.run_s += SecondsSince(start);
      const auto score_start = Clock::now();
      replay::SequenceScores s = scorer.Score(hands);
      result.score_s += SecondsSince(score_start);
      result.scores.Add(s);
      ++result.sequences;
      result.frames += static_cast<std::int64_t>(hands.size());
      row.methods[method] = std::move(s);
    }
    if (scorer.showcase_frame() && showcased_.insert(ref.set).second) {
      ContactShowcase showcase;
      showcase.set = ref.set;
      showcase.sequence = row.name;
      showcase.frame = *scorer.showcase_frame();
      showcase.points = scorer.samples().points;
      showcase.normals = scorer.samples().normals;
      showcase.clean = scorer.showcase_clean_contact();
      for (const auto& [method, s] : row.methods) showcase.methods[method] = s.showcase_contact;
      report_.showcases.push_back(std::move(showcase));
    }
    for (auto& [method, s] : row.methods) s.showcase_contact.clear();
    report_.sequences.push_back(std::move(row));
  }

 private:
  std::vector<HandParams> Run(const std::string& method, const std::string& set,
                              const replay::Recording& rec, const Mesh& mesh,
                              MethodResult& result) {
    std::vector<HandParams> hands;
    hands.reserve(rec.noisy.size());
    if (method == "raw") {
      for (const transports::FrameMsg& f : rec.noisy) hands.push_back(f.hand);
    } else if (method == "one_euro") {
      const OneEuroChoice& c = report_.protocol.one_euro.at(set);
      hands = RunOneEuro(rec.noisy, c.options);
    } else if (method == "stream") {
      filter::RefinerOptions options = config_.refiner.options;
      if (report_.protocol.one_euro_shared_with_stream) {
        const OneEuroChoice& c = report_.protocol.one_euro.at(set);
        options.smoothing.min_cutoff_hz = c.options.min_cutoff_hz;
        options.smoothing.beta = c.options.beta;
        options.smoothing.articulation_min_cutoff_hz = c.options.articulation_min_cutoff_hz;
      }
      filter::Refiner refiner(hands_, device_, objects_, options);
      const auto keep = [&](const filter::RefinedFrame& r) {
        hands.push_back(r.hand);
        ++result.statuses[filter::StatusLabel(r)];
      };
      for (const transports::FrameMsg& f : rec.noisy) {
        for (const filter::RefinedFrame& r : refiner.Push(ToStreamFrame(f))) keep(r);
      }
      for (const filter::RefinedFrame& r : refiner.Flush()) keep(r);
    } else {
      std::vector<filter::TrackedFrame> frames;
      for (const transports::FrameMsg& f : rec.noisy) {
        const filter::StreamFrame s = ToStreamFrame(f);
        frames.push_back({s.hand, s.T_world_object});
      }
      const filter::OfflineResult r = offline_->Run(mesh, OfflineSamples(mesh), frames);
      ++result.statuses[r.fit.usable ? "refined" : "unusable_fit"];
      hands = r.hands;
    }
    return hands;
  }

  /// The offline refinement's samples of the object, drawn as its config says.
  const SurfaceSamples& OfflineSamples(const Mesh& mesh) {
    auto it = offline_samples_.find(&mesh);
    if (it == offline_samples_.end()) {
      it = offline_samples_
               .emplace(&mesh, SampleSurface(mesh, config_.offline->num_points,
                                             config_.offline->sample_seed))
               .first;
    }
    return it->second;
  }

  const Mesh& ObjectMesh(const SequenceRef& ref, const replay::RecordingHeader& header) {
    const fs::path path = ref.root / header.object_mesh;
    auto it = meshes_.find(path.string());
    if (it == meshes_.end()) {
      if (!fs::is_regular_file(path)) {
        throw std::runtime_error(ref.path.string() + ": the object mesh '" + path.string() +
                                 "' does not exist");
      }
      it = meshes_.emplace(path.string(), ReadMesh(path)).first;
      if (it->second.num_faces() != header.object_num_faces) {
        spdlog::warn("{}: {} has {} faces, the recording says {}", ref.path.string(), path.string(),
                     it->second.num_faces(), header.object_num_faces);
      }
      PrepareObjectMesh(it->second, path.string());
    }
    return it->second;
  }

  const EvalConfig& config_;
  EvalReport& report_;
  HandSet hands_;
  const RayDevice device_;
  filter::ObjectLibrary objects_;
  std::map<std::string, Mesh> meshes_;
  /// By mesh, an element of `meshes_`.
  std::map<const Mesh*, SurfaceSamples> offline_samples_;
  std::unique_ptr<filter::OfflineRefiner> offline_;
  std::string stream_missing_, offline_missing_;
  std::set<std::string> showcased_;
};

const std::vector<std::string>& DefaultSets() {
  static const std::vector<std::string> kSets = {"T0.01",  "T0.02", "R-low",
                                                 "R-high", "B",     "tracker"};
  return kSets;
}

void RunEval(const EvalArgs& a) {
  if (a.data.empty() && a.recordings.empty()) {
    throw std::runtime_error("give --data DIR or --recordings PATH...");
  }
  const EvalConfig config = LoadEvalConfig(a.config);
  EvalReport report;
  EvalProtocol& p = report.protocol;
  p.data = a.recordings.empty()
               ? a.data
               : "--recordings (" + std::to_string(a.recordings.size()) + " files)";
  p.split = a.recordings.empty() ? a.split : "(recordings)";
  p.max_sequences = a.max_sequences;
  p.config = a.config;
  p.score = config.score;
  p.one_euro_min_cutoffs_hz = config.one_euro_min_cutoffs_hz;
  p.one_euro_betas = config.one_euro_betas;
  p.one_euro_articulation_min_cutoffs_hz = config.one_euro_articulation_min_cutoffs_hz;
  p.one_euro_derivative_cutoff_hz = config.one_euro_derivative_cutoff_hz;
  p.one_euro_per_set = config.one_euro_per_set;
  p.one_euro_shared_with_stream =
      config.one_euro_shared_with_stream && config.refiner.options.smooth;
  p.stream_contact_cutoff_scale = config.refiner.options.contact_cutoff_scale;
  p.offline_model = config.refiner.options.offline_weights.string();
  report.model = config.refiner.options.streaming_weights.string();

  // The sequences, by set.
  std::vector<SequenceRef> sequences;
  const std::set<std::string> wanted(a.sets.begin(), a.sets.end());
  if (!a.recordings.empty()) {
    std::map<std::string, int> per_set;
    for (const std::string& path : a.recordings) {
      replay::RecordingHeader header = replay::ReadRecording(path).header;
      if (header.noise_set.empty()) header.noise_set = "unnamed";
      if (!wanted.empty() && wanted.count(header.noise_set) == 0) continue;
      if (a.max_sequences > 0 && per_set[header.noise_set] >= a.max_sequences) continue;
      ++per_set[header.noise_set];
      if (std::find(report.sets.begin(), report.sets.end(), header.noise_set) ==
          report.sets.end()) {
        report.sets.push_back(header.noise_set);
      }
      sequences.push_back({header.noise_set, path, FindRoot(path, header.object_mesh)});
    }
  } else {
    for (const std::string& set : a.sets.empty() ? DefaultSets() : a.sets) {
      const std::vector<fs::path> paths =
          RecordingsIn(fs::path(a.data) / a.split / set, a.max_sequences);
      if (paths.empty()) {
        spdlog::warn("no recordings in {}: set '{}' skipped",
                     (fs::path(a.data) / a.split / set).string(), set);
        continue;
      }
      report.sets.push_back(set);
      for (const fs::path& path : paths) sequences.push_back({set, path, a.data});
    }
  }
  if (sequences.empty()) throw std::runtime_error("no recordings to evaluate");
  if (!a.data.empty() && fs::is_regular_file(fs::path(a.data) / "manifest.json")) {
    std::ifstream in(fs::path(a.data) / "manifest.json");
    const nlohmann::json manifest = nlohmann::json::parse(in, nullptr, false);
    if (manifest.is_object() && manifest.contains("seed") && manifest["seed"].is_number()) {
      report.data_seed = manifest["seed"].get<std::uint64_t>();
    }
  }

  Evaluator evaluator(config, report, LoadHands(a.hand, config.refiner.hand));
  for (const std::string& set : report.sets) {
    auto& methods = report.results[set];
    for (const std::string& method : EvalMethods()) methods[method];
    methods["stream"].missing = evaluator.stream_missing();
    methods["offline"].missing = evaluator.offline_missing();
  }

  // One Euro tuning on the validation split.
  const int tune_count = a.max_sequences > 0 && config.tune_max_sequences > 0
                             ? std::min(a.max_sequences, config.tune_max_sequences)
                             : std::max(a.max_sequences, config.tune_max_sequences);
  const auto val_of = [&](const std::string& set) {
    return a.data.empty() ? std::vector<fs::path>()
                          : RecordingsIn(fs::path(a.data) / config.tune_split / set, tune_count);
  };
  const auto untuned = [&](const std::string& why) {
    OneEuroChoice c;
    c.options.derivative_cutoff_hz = config.one_euro_derivative_cutoff_hz;
    c.source = "untuned, the filter's defaults: " + why;
    return c;
  };
  ProgressBar tune_bar("one_euro tuning", static_cast<long>(report.sets.size()));
  if (config.one_euro_per_set) {
    for (const std::string& set : report.sets) {
      const std::vector<fs::path> val = val_of(set);
      p.one_euro[set] = val.empty() ? untuned("no " + config.tune_split + "/" + set + " recordings")
                                    : TuneOneEuro(evaluator.hands(), config, val,
                                                  config.tune_split + "/" + set + ", " +
                                                      std::to_string(val.size()) + " sequences");
      tune_bar.Advance(1, set);
    }
  } else {
    std::vector<fs::path> val;
    for (const std::string& set : report.sets) {
      for (fs::path& v : val_of(set)) val.push_back(std::move(v));
    }
    const OneEuroChoice c = val.empty()
                                ? untuned("no " + config.tune_split + " recordings")
                                : TuneOneEuro(evaluator.hands(), config, val,
                                              config.tune_split + ", every set, " +
                                                  std::to_string(val.size()) + " sequences");
    for (const std::string& set : report.sets) p.one_euro[set] = c;
    tune_bar.Advance(static_cast<long>(report.sets.size()));
  }
  tune_bar.Finish();

  ProgressBar bar("eval", static_cast<long>(sequences.size()));
  for (const SequenceRef& ref : sequences) {
    evaluator.Evaluate(ref);
    bar.Advance(1, ref.set + " " + ref.path.stem().string());
  }
  bar.Finish();

  const std::vector<TargetResult> targets = EvaluateTargets(report);
  const std::string markdown = ToMarkdown(report, targets);
  std::cout << markdown;
  const auto open = [](const std::string& path) {
    const fs::path parent = fs::path(path).parent_path();
    if (!parent.empty()) fs::create_directories(parent);
    return std::ofstream(path);
  };
  if (!a.md.empty()) {
    std::ofstream out = open(a.md);
    out << markdown;
    if (!out) throw std::runtime_error("cannot write '" + a.md + "'");
  }
  if (!a.json.empty()) {
    std::ofstream out = open(a.json);
    out << ToJson(report, targets).dump(2) << "\n";
    if (!out) throw std::runtime_error("cannot write '" + a.json + "'");
  }
  if (!a.plots.empty()) {
    for (const fs::path& path : WriteEvalPlots(report, a.plots)) {
      spdlog::info("wrote {}", path.string());
    }
  }
}

}  // namespace

void RegisterEvalCommand(CLI::App& app) {
  auto args = std::make_shared<EvalArgs>();
  auto* cmd = app.add_subcommand(
      "eval",
      "Quality benchmark: raw, One Euro, the streaming refiner and the offline "
      "refinement on the same held-out sequences, scored against the clean stream.");
  cmd->add_option("--data", args->data,
                  "dataset folder from `toch synth` (DIR/<split>/<set>/*.tochrec); also the source "
                  "of the One Euro tuning split with --recordings")
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--recordings", args->recordings,
                  "score these recordings instead of --data's split (grouped by their noise set; "
                  "the object mesh is looked up in the recording's parent folders)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--split", args->split, "the split of --data to score")->capture_default_str();
  cmd->add_option("--sets", args->sets, "noise sets, comma-separated (default: all six)")
      ->delimiter(',');
  cmd->add_option("--json", args->json, "write the results as JSON");
  cmd->add_option("--md", args->md, "write the markdown report");
  cmd->add_option("--plots", args->plots, "write PNG figures into this folder");
  cmd->add_option("--config", args->config, "eval config (YAML; configs/eval.yaml documents it)")
      ->capture_default_str()
      ->check(CLI::ExistingFile);
  cmd->add_option("--max-sequences", args->max_sequences,
                  "at most this many sequences per set, the first by name (0: all); caps the "
                  "tuning split too")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  AddHandOptions(*cmd, args->hand);
  cmd->callback([args] { RunEval(*args); });
}

}  // namespace toch::app
