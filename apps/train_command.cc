#include <malloc.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "commands.h"
#include "config.h"
#include "hand_options.h"
#include "progress.h"
#include "refiner_config.h"
#include "toch/core/mesh.h"
#include "toch/core/object_frame.h"
#include "toch/filter/network_hand.h"
#include "toch/filter/one_euro.h"
#include "toch/filter/training.h"
#include "toch/replay/recording.h"
#include "toch/service/wire.h"

namespace toch::app {
namespace {

namespace fs = std::filesystem;
using filter::EvaluationReport;
using filter::FieldDataset;
using filter::TrainOptions;

struct TrainArgs {
  std::string config;
  std::string resume;
  std::string init;
  std::string evaluate;
  HandPaths hand;
};

/// What `configs/train.yaml` holds besides the library's options structs.
struct TrainConfig {
  std::string data_dir = "data/synth";
  std::string train_split = "train";
  std::string val_split = "val";
  std::string test_split = "test";
  /// The noise sets trained and validated on, pooled into one dataset.
  std::vector<std::string> noise_sets = {"B"};
  std::vector<std::string> eval_noise_sets;
  int max_sequences = 0;
  std::string out_dir = "models/streaming";
  int64_t steps = 20000;
  int64_t val_interval = 500;
  int val_batches = 8;
  int64_t checkpoint_interval = 1000;
  TrainOptions train;
  filter::FieldDatasetOptions data;
  filter::EvaluationOptions evaluation;
  /// Per noise set, the One Euro filter that the noisy hand passes through, in the object's
  /// frame, before its field is computed: the refiner's `smoothing`, so that the network learns
  /// the input it will read. A set not named is not smoothed.
  std::map<std::string, filter::OneEuroOptions> input_smoothing;
  /// On the train split, each noisy hand's deviation from the clean hand (pose, shape and
  /// translation) is multiplied by this, before `input_smoothing`; 1 leaves it as recorded.
  double train_noise_scale = 1.0;
  /// With `train_noise_scale_min < train_noise_scale`, each recording of the train split draws
  /// its own scale, uniformly in [train_noise_scale_min, train_noise_scale], seeded by `seed`.
  /// Equal (the default): one scale for every recording.
  double train_noise_scale_min = 1.0;
  /// The `hand` section: the model the fields are computed on (`model` only).
  HandPaths hand;
};

TrainConfig ReadConfig(const std::string& path) {
  ConfigNode root = ConfigNode::Load(path);
  TrainConfig c;
  root.Get("data_dir", c.data_dir);
  root.Get("train_split", c.train_split);
  root.Get("val_split", c.val_split);
  root.Get("test_split", c.test_split);
  root.Get("noise_sets", c.noise_sets);
  if (c.noise_sets.empty()) throw root.Error("noise_sets", "must name at least one noise set");
  c.eval_noise_sets = c.noise_sets;
  root.Get("eval_noise_sets", c.eval_noise_sets);
  root.Get("train_noise_scale", c.train_noise_scale);
  if (!(std::isfinite(c.train_noise_scale) && c.train_noise_scale >= 0.0)) {
    throw root.Error("train_noise_scale", "must be finite and >= 0");
  }
  c.train_noise_scale_min = c.train_noise_scale;
  root.Get("train_noise_scale_min", c.train_noise_scale_min);
  if (!(std::isfinite(c.train_noise_scale_min) && c.train_noise_scale_min >= 0.0 &&
        c.train_noise_scale_min <= c.train_noise_scale)) {
    throw root.Error("train_noise_scale_min", "must be finite, >= 0 and at most train_noise_scale");
  }
  root.Get("max_sequences", c.max_sequences);
  root.Get("out_dir", c.out_dir);
  root.Get("steps", c.steps);
  root.Get("val_interval", c.val_interval);
  root.Get("val_batches", c.val_batches);
  root.Get("checkpoint_interval", c.checkpoint_interval);
  root.Get("seed", c.train.seed);
  root.Get("num_threads", c.train.num_threads);
  {
    ConfigNode m = root.Child("model");
    filter::NetworkOptions& n = c.train.network;
    std::string variant = std::string(filter::NetworkVariantName(n.variant));
    m.Get("variant", variant);
    const auto parsed = filter::ParseNetworkVariant(variant);
    if (!parsed)
      throw m.Error("variant", "must be 'offline' or 'streaming', not '" + variant + "'");
    n.variant = *parsed;
    m.Get("encoder_widths", n.encoder_widths);
    m.Get("encoder_gru_hidden", n.encoder_gru_hidden);
    m.Get("latent_dim", n.latent_dim);
    m.Get("decoder_gru_hidden", n.decoder_gru_hidden);
    m.Get("decoder_widths", n.decoder_widths);
    m.Get("head_width", n.head_width);
    m.Get("decoder_reads_input", n.decoder_reads_input);
    m.Get("trace_decay", n.trace_decay);
    m.Get("encoder_points", n.encoder_points);
    m.Get("query_points", n.query_points);
    m.Get("query_radius", n.query_radius);
    m.RejectUnknownKeys();
  }
  {
    ConfigNode d = root.Child("data");
    d.Get("object_samples", c.data.object_samples);
    d.Get("sample_seed", c.data.sample_seed);
    d.Get("max_distance", c.data.max_distance);
    d.Get("max_wrist_distance", c.data.max_wrist_distance);
    d.Get("window", c.data.window);
    d.Get("stride", c.data.stride);
    d.RejectUnknownKeys();
    c.data.query_radius = c.train.network.query_radius;
  }
  {
    ConfigNode o = root.Child("optimizer");
    o.Get("learning_rate", c.train.learning_rate);
    o.Get("weight_decay", c.train.weight_decay);
    o.Get("restart_period", c.train.restart_period);
    o.Get("restart_multiplier", c.train.restart_multiplier);
    o.Get("min_learning_rate", c.train.min_learning_rate);
    o.RejectUnknownKeys();
  }
  {
    ConfigNode b = root.Child("batch");
    b.Get("batch_size", c.train.batch.batch_size);
    b.Get("random_rotation", c.train.batch.random_rotation);
    b.Get("time_reversal_probability", c.train.batch.time_reversal_probability);
    b.RejectUnknownKeys();
  }
  {
    ConfigNode l = root.Child("loss");
    l.Get("positive_weight", c.train.loss.positive_weight);
    l.Get("y_weight", c.train.loss.y_weight);
    l.Get("d_weight", c.train.loss.d_weight);
    l.Get("d_scale", c.train.loss.d_scale);
    l.RejectUnknownKeys();
  }
  {
    ConfigNode e = root.Child("evaluation");
    e.Get("num_points", c.evaluation.num_points);
    e.Get("contact_distance", c.evaluation.contact_distance);
    e.Get("threshold", c.evaluation.threshold);
    e.RejectUnknownKeys();
  }
  {
    ConfigNode smoothing = root.Child("input_smoothing");
    std::vector<std::string> sets = c.noise_sets;
    sets.insert(sets.end(), c.eval_noise_sets.begin(), c.eval_noise_sets.end());
    for (const std::string& set : sets) {
      if (!smoothing.Has(set) || c.input_smoothing.count(set)) continue;
      ConfigNode node = smoothing.Child(set);
      filter::OneEuroOptions options;
      ReadOneEuroKeys(node, options);
      node.RejectUnknownKeys();
      if (Status s = options.Validate(); !s.ok()) throw smoothing.Error(set, s.message());
      c.input_smoothing.emplace(set, options);
    }
    try {
      smoothing.RejectUnknownKeys();
    } catch (const ConfigError& e) {
      throw ConfigError(std::string(e.what()) +
                        " (input_smoothing names sets of noise_sets or eval_noise_sets)");
    }
  }
  c.hand = ReadHandSection(root);
  if (!c.hand.left_model.empty()) {
    throw root.Error("hand", "left_model: a network learns on one template, the right model's; "
                             "left hands are mirrored onto it (remove hand.left_model)");
  }
  root.RejectUnknownKeys();
  for (const Status& s : {c.train.Validate(), c.data.Validate(), c.evaluation.Validate()}) {
    if (!s.ok()) throw std::runtime_error(path + ": " + s.message());
  }
  if (c.steps < 0 || c.val_interval <= 0 || c.val_batches < 0 || c.checkpoint_interval <= 0) {
    throw std::runtime_error(path +
                             ": steps must be >= 0, val_interval and checkpoint_interval "
                             "> 0, val_batches >= 0");
  }
  return c;
}

/// The recordings of `<data_dir>/<split>/<set>/`, sorted by name, at most `max_sequences`.
std::vector<fs::path> RecordingsOf(const TrainConfig& c, const std::string& split,
                                   const std::string& set) {
  const fs::path dir = fs::path(c.data_dir) / split / set;
  if (!fs::is_directory(dir)) {
    throw std::runtime_error("no recordings at '" + dir.string() + "' (run `toch synth` first)");
  }
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.path().extension() == replay::kRecordingExtension) files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  if (c.max_sequences > 0 && static_cast<int>(files.size()) > c.max_sequences) {
    files.resize(c.max_sequences);
  }
  return files;
}

/// `a+b+c`, as the model card and the logs name a pool of noise sets.
std::string JoinSets(const std::vector<std::string>& sets) {
  std::string out;
  for (const std::string& set : sets) out += (out.empty() ? "" : "+") + set;
  return out;
}

/// `clean + scale * (noisy - clean)`, per coordinate of the pose, shape and translation: the
/// synthetic noise, which is added to these coordinates, scaled.
HandParams ScaledNoise(const HandParams& clean, const HandParams& noisy, double scale) {
  HandParams out = noisy;
  const auto scale_each = [scale](const auto& c, auto& n) {
    for (size_t i = 0; i < n.size(); ++i) n[i] = c[i] + scale * (n[i] - c[i]);
  };
  scale_each(clean.pose, out.pose);
  scale_each(clean.betas, out.betas);
  scale_each(clean.trans, out.trans);
  return out;
}

/// Reads every recording of `<data_dir>/<split>/<set>/`, for each of `sets`, into one dataset,
/// its objects read from the dataset root once each.
FieldDataset LoadSplit(const TrainConfig& c, const HandModel& model, const std::string& split,
                       const std::vector<std::string>& sets) {
  std::vector<std::pair<std::string, fs::path>> files;
  for (const std::string& set : sets) {
    for (fs::path& file : RecordingsOf(c, split, set)) files.emplace_back(set, std::move(file));
  }
  FieldDataset data(c.data, model);
  std::map<std::string, int> objects;
  const std::string name = split + "/" + JoinSets(sets);
  ProgressBar progress("fields " + name, static_cast<long>(files.size()));
  const bool scaled =
      split == c.train_split && (c.train_noise_scale != 1.0 || c.train_noise_scale_min != 1.0);
  std::mt19937_64 scale_rng(static_cast<std::uint64_t>(c.train.seed));
  std::uniform_real_distribution<double> scale_draw(c.train_noise_scale_min, c.train_noise_scale);
  for (const auto& [set, file] : files) {
    const double noise_scale = scaled ? scale_draw(scale_rng) : 1.0;
    const replay::Recording rec = replay::ReadRecording(file);
    const std::string& mesh_path = rec.header.object_mesh;
    auto it = objects.find(mesh_path);
    if (it == objects.end()) {
      const Mesh mesh = ReadMesh(fs::path(c.data_dir) / mesh_path);
      it = objects.emplace(mesh_path, data.AddObject(rec.header.object_id, mesh)).first;
    }
    filter::TrackedSequence sequence;
    sequence.name = set + "/" + file.stem().string();
    sequence.object = it->second;
    const auto smoothing = c.input_smoothing.find(set);
    std::optional<filter::HandOneEuroFilter> smoother;
    if (smoothing != c.input_smoothing.end()) smoother.emplace(smoothing->second);
    for (size_t i = 0; i < rec.clean.size(); ++i) {
      const filter::StreamFrame clean = service::ToStreamFrame(rec.clean[i]);
      sequence.clean.push_back({clean.hand, clean.T_world_object});
      filter::StreamFrame noisy = service::ToStreamFrame(rec.noisy[i]);
      if (scaled) noisy.hand = ScaledNoise(clean.hand, noisy.hand, noise_scale);
      if (!smoother) {
        sequence.noisy.push_back({noisy.hand, noisy.T_world_object});
        continue;
      }
      // As the refiner does: the right hand in the object's frame through the filter, then
      // back to the world.
      const ObjectFrame object_frame(noisy.hand.side, noisy.T_world_object);
      const HandParams smoothed =
          smoother->Filter(object_frame.HandToObject(model, noisy.hand), noisy.t_ns);
      sequence.noisy.push_back({object_frame.HandToWorld(model, smoothed), noisy.T_world_object});
    }
    data.AddSequence(sequence);
    progress.Advance();
  }
  progress.Finish();
  std::cout << name << ": " << files.size() << " recordings, " << data.num_frames() << " of "
            << data.num_frames_seen() << " frames kept, " << data.num_windows() << " windows\n";
  return data;
}

/// `1.5`, or `0.25 to 1.5, drawn per recording`, for the model card.
std::string DescribeNoiseScale(const TrainConfig& c) {
  std::ostringstream out;
  if (c.train_noise_scale_min < c.train_noise_scale)
    out << c.train_noise_scale_min << " to " << c.train_noise_scale << ", drawn per recording";
  else
    out << c.train_noise_scale;
  return out.str();
}

/// `B: 4 Hz, beta 0; R-high: 16 Hz, beta 0.1, fingers 1 Hz`, or `none`, for the model card.
std::string DescribeSmoothing(const std::map<std::string, filter::OneEuroOptions>& smoothing) {
  if (smoothing.empty()) return "none";
  std::ostringstream out;
  for (const auto& [set, o] : smoothing) {
    if (out.tellp() > 0) out << "; ";
    out << set << ": " << o.min_cutoff_hz << " Hz, beta " << o.beta;
    if (o.articulation_min_cutoff_hz > 0)
      out << ", fingers " << o.articulation_min_cutoff_hz << " Hz";
    out << ", speed cut-off " << o.derivative_cutoff_hz << " Hz";
  }
  return out.str();
}

std::string Today() {
  const std::time_t now = std::time(nullptr);
  std::ostringstream out;
  out << std::put_time(std::gmtime(&now), "%Y-%m-%d %H:%M UTC");
  return out.str();
}

std::string ReadText(const fs::path& path) {
  std::ifstream in(path);
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

std::vector<EvaluationReport> EvaluateSplits(const TrainConfig& c, const HandModel& model,
                                             const fs::path& weights) {
  std::vector<EvaluationReport> reports;
  for (const std::string& split : {c.val_split, c.test_split}) {
    for (const std::string& set : c.eval_noise_sets) {
      const FieldDataset data = LoadSplit(c, model, split, {set});
      reports.push_back(filter::Evaluate(weights, data, split + "/" + set, c.evaluation));
      std::cout << reports.back().ToMarkdown() << "\n";
    }
  }
  return reports;
}

/// Keeps freed memory in the process: a training step allocates activations of tens of megabytes,
/// which glibc would otherwise map afresh (and page-fault in) on every step, several times slower.
void KeepFreedMemory() {
  mallopt(M_MMAP_MAX, 0);
  mallopt(M_TRIM_THRESHOLD, std::numeric_limits<int>::max());
}

/// How a run's parameters began, for its model card.
std::string DescribeStart(const TrainArgs& a) {
  if (!a.init.empty()) return "fine-tuned from the weights `" + a.init + "` (a fresh optimiser)";
  if (!a.resume.empty()) return "resumed from the checkpoint `" + a.resume + "`";
  return "random parameters (the seed above)";
}

void RunTrain(const TrainArgs& a) {
  TrainConfig c = ReadConfig(a.config);
  const HandSet hands = LoadHands(a.hand, c.hand);
  const HandModel& model = hands.right();
  c.train.network.hand_fingerprint = filter::StoredHandFingerprint(model);
  KeepFreedMemory();
  if (!a.evaluate.empty()) {
    EvaluateSplits(c, model, a.evaluate);
    return;
  }
  const fs::path out_dir(c.out_dir);
  fs::create_directories(out_dir);
  const FieldDataset train = LoadSplit(c, model, c.train_split, c.noise_sets);
  const FieldDataset val = LoadSplit(c, model, c.val_split, c.noise_sets);
  if (train.num_windows() == 0) throw std::runtime_error("no training windows");

  filter::Trainer trainer(c.train);
  if (!a.resume.empty()) {
    trainer.LoadCheckpoint(a.resume);
    std::cout << "resumed from " << a.resume << " at step " << trainer.step() << "\n";
  }
  if (!a.init.empty()) {
    trainer.LoadWeights(a.init);
    std::cout << "fine-tuning from " << a.init << "\n";
  }
  std::cout << "model: " << filter::NetworkVariantName(c.train.network.variant) << ", "
            << trainer.num_parameters() << " parameters\n";
  const fs::path weights = out_dir / "weights.pt";
  const fs::path checkpoint = out_dir / "checkpoint.pt";
  const int64_t first = trainer.step();
  ProgressBar progress("train", static_cast<long>(std::max<int64_t>(0, c.steps - first)));
  const auto start = std::chrono::steady_clock::now();
  filter::LossTerms last_val;
  double smoothed = 0.0;
  std::ostringstream log;
  while (trainer.step() < c.steps) {
    const filter::StepStats stats = trainer.Step(train);
    smoothed =
        trainer.step() == first + 1 ? stats.loss.total : 0.98 * smoothed + 0.02 * stats.loss.total;
    std::ostringstream note;
    note << std::setprecision(4) << "loss " << smoothed << " lr " << stats.learning_rate;
    if (trainer.step() % c.val_interval == 0 || trainer.step() == c.steps) {
      last_val = trainer.Validate(val, c.val_batches, c.train.seed + 1);
      log << "| " << trainer.step() << " | " << smoothed << " | " << last_val.total << " | "
          << last_val.bce << " | " << last_val.y << " | " << last_val.d << " |\n";
      note << " val " << last_val.total;
    }
    if (trainer.step() % c.checkpoint_interval == 0 || trainer.step() == c.steps) {
      trainer.SaveCheckpoint(checkpoint);
      trainer.SaveWeights(weights);
    }
    progress.Advance(1, note.str());
  }
  progress.Finish();
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  trainer.SaveWeights(weights);
  trainer.SaveCheckpoint(checkpoint);
  const std::vector<EvaluationReport> reports = EvaluateSplits(c, model, weights);

  std::ofstream card(out_dir / "model_card.md");
  card << "# TOCH denoiser: " << filter::NetworkVariantName(c.train.network.variant) << "\n\n"
       << "- Date: " << Today() << "\n"
       << "- Data: `" << c.data_dir << "`, trained on `" << c.train_split << "/"
       << JoinSets(c.noise_sets) << "` (" << train.num_frames() << " frames kept of "
       << train.num_frames_seen() << ", " << train.num_windows() << " windows, "
       << train.num_objects() << " objects), validated "
       << "on `" << c.val_split << "/" << JoinSets(c.noise_sets) << "`\n"
       << "- Input smoothing (One Euro on the noisy hand in the object's frame, as the refiner's "
          "`smoothing`): "
       << DescribeSmoothing(c.input_smoothing) << "\n"
       << "- Noise scale on `" << c.train_split << "`: " << DescribeNoiseScale(c) << "\n"
       << "- Seed: " << c.train.seed << " (parameters and batches), object samples seed "
       << c.data.sample_seed << "\n"
       << "- Start: " << DescribeStart(a) << "\n"
       << "- Hand model: "
       << (c.train.network.hand_fingerprint.empty()
               ? std::string("the embedded default hand")
               : "`" + c.train.network.hand_fingerprint + "` (" + c.hand.model +
                     "; the weights belong with that model)")
       << "\n"
       << "- Parameters: " << trainer.num_parameters() << "\n"
       << "- Steps: " << trainer.step() << " (this run: " << trainer.step() - first << ", "
       << std::fixed << std::setprecision(1) << wall_s << " s wall, " << std::setprecision(3)
       << (trainer.step() > first ? wall_s / (trainer.step() - first) : 0) << " s per step, "
       << c.train.num_threads << " threads)\n"
       << "- Weights: `weights.pt` (network options as JSON inside: "
       << "`" << c.train.network.ToJson() << "`)\n\n"
       << "## Validation loss\n\n| step | train loss (smoothed) | val loss | val BCE | val y MSE | "
          "val d term |\n|---|---|---|---|---|---|\n"
       << log.str() << "\n## Evaluation (noisy input vs denoised, against the clean field)\n\n";
  for (const EvaluationReport& r : reports) card << r.ToMarkdown() << "\n";
  card << "## Config (`" << a.config << "`)\n\n```yaml\n" << ReadText(a.config) << "```\n";
  std::cout << "wrote " << weights.string() << " and " << (out_dir / "model_card.md").string()
            << "\n";
}

}  // namespace

void RegisterTrainCommand(CLI::App& app) {
  auto args = std::make_shared<TrainArgs>();
  auto* cmd = app.add_subcommand(
      "train", "Train the TOCH denoiser on `toch synth` recordings (configs/train.yaml).");
  cmd->add_option("--config", args->config, "training config (YAML)")
      ->required()
      ->check(CLI::ExistingFile);
  auto* resume = cmd->add_option("--resume", args->resume, "checkpoint to continue from")
                     ->check(CLI::ExistingFile);
  cmd->add_option("--evaluate", args->evaluate,
                  "only evaluate these weights on the config's val and test splits")
      ->check(CLI::ExistingFile)
      ->excludes(resume);
  cmd->add_option("--init", args->init,
                  "weights to start from (a fine-tune: fresh optimiser, step 0)")
      ->check(CLI::ExistingFile)
      ->excludes(resume);
  AddHandOptions(*cmd, args->hand, /*with_left=*/false);
  cmd->callback([args] { RunTrain(*args); });
}

}  // namespace toch::app
