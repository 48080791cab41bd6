#include "toch/eval/evaluator.h"

#include <spdlog/spdlog.h>

#include <chrono>
#include <memory>
#include <set>
#include <stdexcept>
#include <utility>

#include "toch/core/mesh.h"
#include "toch/core/mesh_repair.h"
#include "toch/service/wire.h"
#include "toch/filter/jitter_estimator.h"
#include "toch/replay/recording.h"

namespace toch::eval {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

/// The jitter of a noisy stream's parameters and of its keypoints posed by `model`, over all
/// its frames.
InputJitter JitterOf(const HandModel& model, const std::vector<transports::FrameMsg>& frames) {
  InputJitter out;
  filter::JitterEstimator params(static_cast<int>(frames.size()));
  std::vector<Keypoints> keypoints;
  for (const transports::FrameMsg& f : frames) {
    params.Add(f.hand);
    keypoints.push_back(model.Pose(f.hand).keypoints);
  }
  out.params = *params.Estimate(3);
  std::vector<double> second;
  for (std::size_t t = 2; t < keypoints.size(); ++t) {
    const Keypoints d = keypoints[t] - 2.0 * keypoints[t - 1] + keypoints[t - 2];
    second.insert(second.end(), d.data(), d.data() + d.size());
  }
  out.keypoints_m = filter::SigmaFromSecondDifferences(std::move(second));
  return out;
}

/// Runs the methods on one recording at a time and scores them into `report`.
class Evaluator {
 public:
  Evaluator(const HandSet& hands, const EvalOptions& options, EvalReport& report)
      : hands_(hands), options_(options), report_(report) {}

  /// Constructs the offline refiner; returns why it cannot run, or an empty string.
  std::string LoadOffline() {
    try {
      offline_ = std::make_unique<filter::OfflineRefiner>(hands_, device_, *options_.offline);
    } catch (const std::exception& e) {
      return e.what();
    }
    return "";
  }

  void Evaluate(const SequenceRef& ref) {
    const replay::Recording rec = replay::ReadRecording(ref.path);
    const Mesh& mesh = ObjectMesh(ref, rec.header);
    if (objects_.Find(rec.header.object_id) == nullptr) {
      objects_.Add(rec.header.object_id, mesh, options_.num_points, options_.sample_seed);
    }
    const Side side = rec.clean.empty() ? Side::kRight : rec.clean.front().hand.side;
    replay::SequenceScorer scorer(hands_.For(side), device_, mesh, rec.clean, options_.score);
    if (rec.noisy.size() >= 3)
      report_.input_jitter[ref.set].push_back(JitterOf(hands_.For(side), rec.noisy));
    SequenceRow row;
    row.set = ref.set;
    row.name = ref.path.stem().string();
    auto& methods = report_.results[ref.set];
    const std::vector<replay::Phase> phases =
        replay::FramePhases(rec.header, static_cast<std::int64_t>(rec.clean.size()));
    for (const std::string& method : EvalMethods()) {
      MethodResult& result = methods[method];
      if (!result.missing.empty()) continue;
      const auto start = Clock::now();
      const std::vector<HandParams> hands = Run(method, ref.set, rec, mesh, result);
      result.run_s += SecondsSince(start);
      const auto score_start = Clock::now();
      replay::SequenceScores s = scorer.Score(hands, phases);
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
      hands = RunOneEuro(rec.noisy, report_.protocol.one_euro.at(set).options);
    } else if (method == "one_euro_pooled") {
      hands = RunOneEuro(rec.noisy, report_.protocol.one_euro_pooled.options);
    } else if (method == "one_euro_adaptive") {
      hands = RunOneEuro(rec.noisy, report_.protocol.one_euro_adaptive.options);
    } else if (method == "stream" || method == "fit_only") {
      filter::RefinerOptions options = options_.refiner;
      options.denoise = method == "stream";
      filter::Refiner refiner(hands_, device_, objects_, options);
      const auto keep = [&](const filter::RefinedFrame& r) {
        hands.push_back(r.hand);
        ++result.statuses[filter::StatusLabel(r)];
        if (!r.fit_status) return;
        ++result.fits;
        result.network_share_sum += r.network_share;
        if (*r.fit_status == FitStatus::kBudgetExhausted) ++result.fit_budget_hits;
        if (r.fit_cpu_time_ran_out) ++result.fit_cpu_guard_hits;
        if (r.correction_scale < 1.0) ++result.bounded;
      };
      for (const transports::FrameMsg& f : rec.noisy) {
        for (const filter::RefinedFrame& r : refiner.Push(service::ToStreamFrame(f))) keep(r);
      }
      for (const filter::RefinedFrame& r : refiner.Flush()) keep(r);
    } else {
      std::vector<filter::TrackedFrame> frames;
      for (const transports::FrameMsg& f : rec.noisy) frames.push_back(service::ToTrackedFrame(f));
      const filter::OfflineResult r = offline_->Run(mesh, OfflineSamples(mesh), frames);
      ++result.statuses[r.fit.usable ? "refined" : "unusable_fit"];
      hands = r.hands;
    }
    return hands;
  }

  /// The offline refinement's samples of the object, drawn as its options say.
  const SurfaceSamples& OfflineSamples(const Mesh& mesh) {
    auto it = offline_samples_.find(&mesh);
    if (it == offline_samples_.end()) {
      it = offline_samples_
               .emplace(&mesh, SampleSurface(mesh, options_.offline_num_points,
                                             options_.offline_sample_seed))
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

  HandSet hands_;
  const EvalOptions& options_;
  EvalReport& report_;
  const RayDevice device_;
  filter::ObjectLibrary objects_{device_};
  std::map<std::string, Mesh> meshes_;
  /// By mesh, an element of `meshes_`.
  std::map<const Mesh*, SurfaceSamples> offline_samples_;
  std::unique_ptr<filter::OfflineRefiner> offline_;
  std::set<std::string> showcased_;
};

/// Tunes `one_euro` on each set's validation recordings, and `one_euro_pooled` and
/// `one_euro_adaptive` on all of them, into `p`; a baseline in `missing` is not tuned.
void TuneOneEuroBaselines(const HandSet& model, const EvalOptions& options,
                          const EvalInputs& inputs,
                          const std::map<std::string, std::string>& missing,
                          const EvalProgress& progress, EvalProtocol& p) {
  const auto runs = [&missing](const char* method) { return missing.count(method) == 0; };
  const std::vector<std::string>& sets = inputs.sequences.sets;
  const long total = static_cast<long>(sets.size()) + 2;
  long done = 0;
  std::vector<TuningSequence> pooled;
  for (const std::string& set : sets) {
    std::vector<TuningSequence> val;
    if (const auto it = inputs.tuning.find(set); it != inputs.tuning.end()) {
      for (const fs::path& path : it->second) val.push_back(ReadTuningSequence(model, path));
    }
    if (!runs("one_euro")) {
      p.one_euro[set] = UntunedOneEuro(options.one_euro, missing.at("one_euro"));
    } else {
      p.one_euro[set] = val.empty()
                            ? UntunedOneEuro(options.one_euro, "no " + inputs.tuning_split + "/" +
                                                                   set + " recordings")
                            : TuneOneEuro(model, options.one_euro, val,
                                          inputs.tuning_split + "/" + set + ", " +
                                              std::to_string(val.size()) + " sequences");
    }
    for (TuningSequence& s : val) pooled.push_back(std::move(s));
    if (progress) progress("one_euro tuning", ++done, total, set);
  }
  const auto tune_pooled = [&](const char* method, const OneEuroGrid& grid) {
    if (!runs(method)) return UntunedOneEuro(grid, missing.at(method));
    return pooled.empty() ? UntunedOneEuro(grid, "no " + inputs.tuning_split + " recordings")
                          : TuneOneEuro(model, grid, pooled,
                                        inputs.tuning_split + ", every set, " +
                                            std::to_string(pooled.size()) + " sequences");
  };
  p.one_euro_pooled = tune_pooled("one_euro_pooled", options.one_euro);
  if (progress) progress("one_euro tuning", ++done, total, "every set");
  OneEuroGrid adaptive = options.one_euro;
  adaptive.adaptation = options.one_euro_adaptation;
  p.one_euro_adaptive = tune_pooled("one_euro_adaptive", adaptive);
  if (progress) progress("one_euro tuning", ++done, total, "every set, adaptive");
}

}  // namespace

Status EvalOptions::Validate() const {
  if (refiner.lookahead != 0) {
    return ViolatedConstraint("EvalOptions::refiner.lookahead", refiner.lookahead,
                              "0 (`stream` is the causal refiner)");
  }
  if (Status s = refiner.Validate(); !s.ok()) return s;
  if (num_points <= 0) return Status::Error("EvalOptions::num_points must be positive");
  if (Status s = score.Validate(); !s.ok()) return s;
  if (one_euro.adaptation) {
    return Status::Error("EvalOptions::one_euro.adaptation is set: it is one_euro_adaptation");
  }
  if (Status s = one_euro.Validate(); !s.ok()) return s;
  {
    OneEuroGrid adaptive = one_euro;
    adaptive.adaptation = one_euro_adaptation;
    if (Status s = adaptive.Validate(); !s.ok()) return s;
  }
  if (offline) {
    if (Status s = offline->Validate(); !s.ok()) return s;
    if (offline_num_points <= 0) {
      return Status::Error("EvalOptions::offline_num_points must be positive");
    }
  }
  return Status::Ok();
}

EvalReport Evaluate(const HandSet& model, const EvalOptions& options, const EvalInputs& inputs,
                    const EvalProgress& progress) {
  if (Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  if (inputs.sequences.sequences.empty()) {
    throw std::invalid_argument("no recordings to evaluate");
  }
  EvalReport report;
  report.sets = inputs.sequences.sets;
  report.model = options.refiner.streaming_weights.string();
  EvalProtocol& p = report.protocol;
  p.score = options.score;
  p.one_euro_grid = options.one_euro;
  p.one_euro_adaptation = options.one_euro_adaptation;
  p.stream = options.refiner;
  if (options.offline) p.offline_model = options.offline->weights.string();

  Evaluator evaluator(model, options, report);
  std::map<std::string, std::string> missing = inputs.missing;
  if (!options.offline && missing.count("offline") == 0) {
    missing["offline"] = "no offline refinement configured";
  }
  if (missing.count("offline") == 0) {
    if (std::string why = evaluator.LoadOffline(); !why.empty()) missing["offline"] = why;
  }
  for (const std::string& set : report.sets) {
    auto& methods = report.results[set];
    for (const std::string& method : EvalMethods()) {
      const auto it = missing.find(method);
      methods[method].missing = it == missing.end() ? "" : it->second;
    }
  }

  TuneOneEuroBaselines(model, options, inputs, missing, progress, p);

  const long total = static_cast<long>(inputs.sequences.sequences.size());
  long done = 0;
  for (const SequenceRef& ref : inputs.sequences.sequences) {
    evaluator.Evaluate(ref);
    if (progress) progress("eval", ++done, total, ref.set + " " + ref.path.stem().string());
  }
  return report;
}

}  // namespace toch::eval
