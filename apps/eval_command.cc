// `toch eval`: the quality benchmark (docs/EVAL.md). This file reads the arguments, the eval
// config (configs/eval.yaml) and the targets file (configs/eval_targets.yaml); the benchmark
// itself is the eval library (eval/include/toch/eval/evaluator.h).

#include <spdlog/spdlog.h>

#include <algorithm>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <optional>

#include "cli_util.h"
#include "commands.h"
#include "config.h"
#include "offline_config.h"
#include "progress.h"
#include "refiner_config.h"
#include "service_config.h"
#include "toch/eval/evaluator.h"
#include "toch/eval/plots.h"
#include "toch/eval/report.h"
#include "toch/eval/targets.h"
#include "toch/replay/dataset.h"

namespace toch::app {
namespace {

namespace fs = std::filesystem;

struct EvalArgs {
  std::string data;
  std::vector<std::string> recordings;
  std::string split = "test";
  std::vector<std::string> sets;
  std::vector<std::string> methods;
  std::string json;
  std::string md;
  std::string plots;
  std::string config = "configs/eval.yaml";
  std::string targets;
  int max_sequences = 0;
  HandPaths hand;
};

/// configs/eval.yaml, every key documented there.
struct EvalConfig {
  eval::EvalOptions options;
  /// The refiner's config that `stream` and `fit_only` run (configs/live.yaml).
  std::string stream_config = "configs/live.yaml";
  std::string tune_split = "val";
  int tune_max_sequences = 10;
  /// The offline method's config (configs/offline.yaml); its weights are `model.offline`'s.
  std::string offline_config = "configs/offline.yaml";
  /// The targets file (configs/eval_targets.yaml).
  std::string targets = "configs/eval_targets.yaml";
  /// The live config's `hand` section: the models the recordings are posed with.
  HandPaths hand;
};

EvalConfig LoadEvalConfig(const std::string& path) {
  EvalConfig c;
  eval::EvalOptions& o = c.options;
  ConfigNode root = ConfigNode::Load(path);
  ConfigNode stream = root.Child("stream");
  stream.Get("config", c.stream_config);
  stream.RejectUnknownKeys();
  if (!fs::is_regular_file(c.stream_config)) {
    throw stream.Error("config", "names '" + c.stream_config +
                                     "', which does not exist; relative paths are read from the "
                                     "current folder (run from the repository root, where "
                                     "configs/live.yaml ships)");
  }
  const RefinerConfig stream_refiner = LoadRefinerOfLiveConfig(c.stream_config);
  o.refiner = stream_refiner.options;
  c.hand = stream_refiner.hand;
  o.num_points = stream_refiner.num_points;
  o.sample_seed = stream_refiner.sample_seed;
  if (o.refiner.lookahead != 0) {
    throw ConfigError(c.stream_config +
                      ": refiner.lookahead must be 0 for `toch eval`: `stream` is the causal "
                      "refiner (the key stream.config of " +
                      path + " names this file)");
  }
  ConfigNode model = root.Child("model");
  std::string offline_weights = "models/offline/weights.pt";
  model.Get("offline", offline_weights);
  model.RejectUnknownKeys();

  ConfigNode metrics = root.Child("metrics");
  metrics.Get("iv_frame_stride", o.score.iv_frame_stride);
  double voxel_mm = 1e3 * o.score.iv.voxel_size_m;
  metrics.Get("iv_voxel_mm", voxel_mm);
  o.score.iv.voxel_size_m = 1e-3 * voxel_mm;
  double contact_mm = 1e3 * o.score.contact.max_distance_m;
  metrics.Get("contact_distance_mm", contact_mm);
  o.score.contact.max_distance_m = 1e-3 * contact_mm;
  metrics.Get("contact_points", o.score.num_contact_points);
  metrics.RejectUnknownKeys();
  root.Get("seed", o.score.sample_seed);
  o.score.field = o.refiner.field;
  if (Status s = o.score.Validate(); !s.ok()) throw ConfigError(path + ": " + s.message());

  ConfigNode one_euro = root.Child("one_euro");
  one_euro.Get("min_cutoff_hz", o.one_euro.min_cutoffs_hz);
  one_euro.Get("beta", o.one_euro.betas);
  one_euro.Get("articulation_min_cutoff_hz", o.one_euro.articulation_min_cutoffs_hz);
  one_euro.Get("derivative_cutoff_hz", o.one_euro.derivative_cutoff_hz);
  one_euro.Get("tune_split", c.tune_split);
  one_euro.Get("tune_max_sequences", c.tune_max_sequences);
  {
    ConfigNode adaptive = one_euro.Child("adaptive");
    ReadNoiseAdaptationKeys(adaptive, o.one_euro_adaptation);
    adaptive.RejectUnknownKeys();
  }
  one_euro.RejectUnknownKeys();
  if (o.one_euro.min_cutoffs_hz.empty()) throw one_euro.Error("min_cutoff_hz", "is empty");
  if (o.one_euro.betas.empty()) throw one_euro.Error("beta", "is empty");
  if (o.one_euro.articulation_min_cutoffs_hz.empty()) {
    throw one_euro.Error("articulation_min_cutoff_hz", "is empty");
  }
  if (c.tune_max_sequences < 0) throw one_euro.Error("tune_max_sequences", "must be >= 0");
  if (Status s = o.one_euro.Validate(); !s.ok()) {
    throw ConfigError(path + ": one_euro: " + s.message());
  }

  ConfigNode offline = root.Child("offline");
  offline.Get("config", c.offline_config);
  offline.RejectUnknownKeys();
  if (fs::is_regular_file(c.offline_config)) {
    const OfflineConfig offline_config = LoadOfflineConfig(c.offline_config, stream_refiner);
    o.offline = offline_config.options;
    o.offline->weights = offline_weights;
    o.offline_num_points = offline_config.num_points;
    o.offline_sample_seed = offline_config.sample_seed;
  }
  root.Get("targets", c.targets);

  root.RejectUnknownKeys();
  return c;
}

/// The targets file (configs/eval_targets.yaml documents it).
std::vector<eval::TargetSpec> LoadTargets(const std::string& path) {
  ConfigNode root = ConfigNode::Load(path);
  std::vector<eval::TargetSpec> specs;
  std::vector<ConfigNode> items = root.Items("targets");
  root.RejectUnknownKeys();
  if (items.empty()) throw root.Error("targets", "must list at least one target");
  for (ConfigNode& item : items) {
    eval::TargetSpec spec;
    std::string metric, quantity;
    item.Get("set", spec.set);
    item.Get("metric", metric);
    item.Get("method", spec.method);
    item.Get("reference", spec.reference);
    item.Get("quantity", quantity);
    item.Get("op", spec.op);
    item.Get("threshold", spec.threshold);
    item.RejectUnknownKeys();
    for (const char* key : {"set", "metric", "quantity", "op", "threshold"}) {
      if (!item.Has(key)) throw item.Error(key, "is required");
    }
    const std::optional<eval::EvalMetric> m = eval::MetricByKey(metric);
    if (!m) {
      std::string keys;
      for (const eval::EvalMetricInfo& info : eval::EvalMetrics()) {
        keys += (keys.empty() ? "" : ", ") + std::string(info.key);
      }
      throw item.Error("metric", "'" + metric + "' is not a metric (one of " + keys + ")");
    }
    spec.metric = *m;
    const std::optional<eval::TargetQuantity> q = eval::TargetQuantityByName(quantity);
    if (!q) {
      throw item.Error("quantity", "'" + quantity +
                                       "' is not a quantity (one of value, difference, "
                                       "change_pct, ratio)");
    }
    spec.quantity = *q;
    if (Status s = spec.Validate(); !s.ok()) {
      std::string methods;
      for (const std::string& name : eval::EvalMethods()) {
        methods += (methods.empty() ? "" : ", ") + name;
      }
      throw item.Error("set", s.message() + " (the methods are " + methods + ")");
    }
    specs.push_back(std::move(spec));
  }
  return specs;
}

/// Progress bars on stderr, one per stage of `eval::Evaluate`.
class EvalProgressBars {
 public:
  void operator()(const std::string& stage, long done, long total, const std::string& item) {
    Stage& s = stages_[stage];
    if (!s.bar) s.bar = std::make_unique<ProgressBar>(stage, total);
    s.bar->Advance(done - s.done, item);
    s.done = done;
    if (done == total) s.bar->Finish();
  }

 private:
  struct Stage {
    std::unique_ptr<ProgressBar> bar;
    long done = 0;
  };
  std::map<std::string, Stage> stages_;
};

void RunEval(const EvalArgs& a) {
  if (a.data.empty() && a.recordings.empty()) {
    throw std::runtime_error("give --data DIR or --recordings PATH...");
  }
  const EvalConfig config = LoadEvalConfig(a.config);
  const std::string targets_path = a.targets.empty() ? config.targets : a.targets;
  if (!fs::is_regular_file(targets_path)) {
    throw std::runtime_error(
        "the targets file '" + targets_path + "' does not exist (" +
        (a.targets.empty() ? "key targets of " + a.config : std::string("--targets")) +
        "); relative paths are read from the current folder: run from the repository root, "
        "where configs/eval_targets.yaml ships, or give its path with --targets");
  }
  const std::vector<eval::TargetSpec> targets = LoadTargets(targets_path);

  eval::EvalInputs inputs;
  if (!a.recordings.empty()) {
    inputs.sequences = eval::RecordingSequences(
        std::vector<fs::path>(a.recordings.begin(), a.recordings.end()), a.sets, a.max_sequences);
  } else {
    inputs.sequences = eval::DatasetSequences(a.data, a.split, a.sets, a.max_sequences);
  }
  if (inputs.sequences.sequences.empty()) throw std::runtime_error("no recordings to evaluate");

  const int tune_count = a.max_sequences > 0 && config.tune_max_sequences > 0
                             ? std::min(a.max_sequences, config.tune_max_sequences)
                             : std::max(a.max_sequences, config.tune_max_sequences);
  if (!a.data.empty()) {
    for (const std::string& set : inputs.sequences.sets) {
      inputs.tuning[set] =
          replay::RecordingsIn(fs::path(a.data) / config.tune_split / set, tune_count);
    }
  }
  inputs.tuning_split = config.tune_split;
  const filter::RefinerOptions& r = config.options.refiner;
  if (auto reason =
          MissingWeightsReason(r.streaming_weights, "model.streaming of " + config.stream_config)) {
    inputs.missing["stream"] = *reason;
  }
  if (!config.options.offline) {
    inputs.missing["offline"] =
        "the offline config '" + config.offline_config + "' does not exist (key offline.config)";
  } else if (auto reason = MissingWeightsReason(config.options.offline->weights, "model.offline")) {
    inputs.missing["offline"] = *reason;
  }

  if (!a.methods.empty()) {
    for (const std::string& m : a.methods) {
      const std::vector<std::string>& known = eval::EvalMethods();
      if (std::find(known.begin(), known.end(), m) == known.end()) {
        std::string list;
        for (const std::string& k : known) list += (list.empty() ? "" : ", ") + k;
        throw std::runtime_error("--methods: unknown method '" + m + "'; the methods are " + list);
      }
    }
    for (const std::string& m : eval::EvalMethods()) {
      if (std::find(a.methods.begin(), a.methods.end(), m) == a.methods.end()) {
        inputs.missing[m] = "not run (--methods)";
      }
    }
  }

  EvalProgressBars bars;
  eval::EvalReport report =
      eval::Evaluate(LoadHands(a.hand, config.hand), config.options, inputs,
                     [&bars](const std::string& stage, long done, long total,
                             const std::string& item) { bars(stage, done, total, item); });
  eval::EvalProtocol& p = report.protocol;
  p.data = a.recordings.empty()
               ? a.data
               : "--recordings (" + std::to_string(a.recordings.size()) + " files)";
  p.split = a.recordings.empty() ? a.split : "(recordings)";
  p.max_sequences = a.max_sequences;
  p.config = a.config;
  p.stream_config = config.stream_config;
  if (config.options.offline) p.offline_model = config.options.offline->weights.string();
  if (!a.data.empty()) report.data_seed = eval::ReadDatasetSeed(a.data);

  const std::vector<eval::TargetResult> checked = eval::EvaluateTargets(report, targets);
  const std::string markdown = eval::ToMarkdown(report, checked);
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
    out << eval::ToJson(report, checked).dump(2) << "\n";
    if (!out) throw std::runtime_error("cannot write '" + a.json + "'");
  }
  if (!a.plots.empty()) {
    for (const fs::path& path : eval::WriteEvalPlots(report, a.plots)) {
      spdlog::info("wrote {}", path.string());
    }
  }
}

}  // namespace

void RegisterEvalCommand(CLI::App& app) {
  auto args = std::make_shared<EvalArgs>();
  auto* cmd = app.add_subcommand(
      "eval",
      "Quality benchmark: raw, One Euro (tuned per set, pooled and noise-adaptive), the refiner "
      "without its denoiser (fit_only), the streaming refiner with the live config's settings "
      "(stream) and the offline refinement, on the same held-out sequences, scored against the "
      "clean stream and checked against the targets (docs/EVAL.md).");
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
  cmd->add_option("--methods", args->methods,
                  "run only these methods, comma-separated (default: all; the others are "
                  "reported as not run)")
      ->delimiter(',');
  cmd->add_option("--json", args->json, "write the results as JSON");
  cmd->add_option("--md", args->md, "write the markdown report");
  cmd->add_option("--plots", args->plots, "write PNG figures into this folder");
  cmd->add_option("--config", args->config, "eval config (YAML; configs/eval.yaml documents it)")
      ->capture_default_str()
      ->check(CLI::ExistingFile);
  cmd->add_option("--targets", args->targets,
                  "the targets file (YAML; default: the eval config's `targets` key, "
                  "configs/eval_targets.yaml, which documents it)")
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
