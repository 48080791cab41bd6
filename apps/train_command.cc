#include <malloc.h>

#include <algorithm>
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
#include <sstream>
#include <string>
#include <vector>

#include "commands.h"
#include "config.h"
#include "hand_options.h"
#include "progress.h"
#include "refiner_config.h"
#include "toch/filter/network_hand.h"
#include "toch/filter/one_euro.h"
#include "toch/filter/training.h"
#include "toch/training/recording_fields.h"
#include "toch/training/training_run.h"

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
  std::string train_split = "train";
  std::string val_split = "val";
  std::string test_split = "test";
  /// The noise sets trained and validated on, pooled into one dataset.
  std::vector<std::string> noise_sets = {"B"};
  std::vector<std::string> eval_noise_sets;
  /// The dataset root, the noise scale of the train split, the input smoothing, the fields.
  training::RecordingFieldsOptions fields;
  training::TrainingRunOptions run;
  TrainOptions train;
  filter::EvaluationOptions evaluation;
  /// The `hand` section: the model the fields are computed on (`model` only).
  HandPaths hand;
};

TrainConfig ReadConfig(const std::string& path) {
  ConfigNode root = ConfigNode::Load(path);
  TrainConfig c;
  std::string data_dir = c.fields.data_dir.string();
  root.Get("data_dir", data_dir);
  c.fields.data_dir = data_dir;
  root.Get("train_split", c.train_split);
  root.Get("val_split", c.val_split);
  root.Get("test_split", c.test_split);
  root.Get("noise_sets", c.noise_sets);
  if (c.noise_sets.empty()) throw root.Error("noise_sets", "must name at least one noise set");
  c.eval_noise_sets = c.noise_sets;
  root.Get("eval_noise_sets", c.eval_noise_sets);
  double& scale = c.fields.noise_scale_max;
  double& scale_min = c.fields.noise_scale_min;
  root.Get("train_noise_scale", scale);
  if (!(std::isfinite(scale) && scale >= 0.0)) {
    throw root.Error("train_noise_scale", "must be finite and >= 0");
  }
  scale_min = scale;
  root.Get("train_noise_scale_min", scale_min);
  if (!(std::isfinite(scale_min) && scale_min >= 0.0 && scale_min <= scale)) {
    throw root.Error("train_noise_scale_min", "must be finite, >= 0 and at most train_noise_scale");
  }
  root.Get("max_sequences", c.fields.max_sequences);
  std::string out_dir = c.run.out_dir.string();
  root.Get("out_dir", out_dir);
  c.run.out_dir = out_dir;
  root.Get("steps", c.run.steps);
  root.Get("val_interval", c.run.val_interval);
  root.Get("val_batches", c.run.val_batches);
  root.Get("checkpoint_interval", c.run.checkpoint_interval);
  root.Get("seed", c.train.seed);
  c.fields.noise_scale_seed = c.train.seed;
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
    filter::FieldDatasetOptions& fields = c.fields.fields;
    d.Get("object_samples", fields.object_samples);
    d.Get("sample_seed", fields.sample_seed);
    d.Get("max_distance", fields.max_distance);
    d.Get("max_wrist_distance", fields.max_wrist_distance);
    d.Get("window", fields.window);
    d.Get("stride", fields.stride);
    d.RejectUnknownKeys();
    fields.query_radius = c.train.network.query_radius;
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
      if (!smoothing.Has(set) || c.fields.input_smoothing.count(set)) continue;
      ConfigNode node = smoothing.Child(set);
      filter::OneEuroOptions options;
      ReadOneEuroKeys(node, options);
      node.RejectUnknownKeys();
      if (Status s = options.Validate(); !s.ok()) throw smoothing.Error(set, s.message());
      c.fields.input_smoothing.emplace(set, options);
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
  for (const Status& s :
       {c.train.Validate(), c.fields.Validate(), c.run.Validate(), c.evaluation.Validate()}) {
    if (!s.ok()) throw std::runtime_error(path + ": " + s.message());
  }
  return c;
}

/// The fields of `split`'s recordings of `sets`, with a progress bar and a summary line.
FieldDataset LoadSplit(const TrainConfig& c, const HandModel& model, const std::string& split,
                       const std::vector<std::string>& sets) {
  const std::string name = split + "/" + training::JoinSets(sets);
  std::optional<ProgressBar> progress;
  long recordings = 0;
  FieldDataset data = training::LoadRecordingFields(
      c.fields, model, split, sets, split == c.train_split, [&](long done, long total) {
        if (!progress) progress.emplace("fields " + name, total);
        progress->Advance();
        if (done == total) progress->Finish();
        recordings = total;
      });
  std::cout << name << ": " << recordings << " recordings, " << data.num_frames() << " of "
            << data.num_frames_seen() << " frames kept, " << data.num_windows() << " windows\n";
  return data;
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
  const FieldDataset train = LoadSplit(c, model, c.train_split, c.noise_sets);
  const FieldDataset val = LoadSplit(c, model, c.val_split, c.noise_sets);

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
  ProgressBar progress("train",
                       static_cast<long>(std::max<int64_t>(0, c.run.steps - trainer.step())));
  const training::TrainingRunResult run =
      training::RunTraining(trainer, train, val, c.run, c.train.seed + 1,
                            [&](int64_t, const std::string& note) { progress.Advance(1, note); });
  progress.Finish();
  const fs::path weights = c.run.out_dir / "weights.pt";

  training::ModelCardFacts facts;
  facts.date = Today();
  facts.data_dir = c.fields.data_dir.string();
  facts.train_split = c.train_split;
  facts.val_split = c.val_split;
  facts.noise_sets = c.noise_sets;
  facts.train_frames = train.num_frames();
  facts.train_frames_seen = train.num_frames_seen();
  facts.train_windows = train.num_windows();
  facts.train_objects = train.num_objects();
  facts.input_smoothing = training::DescribeSmoothing(c.fields.input_smoothing);
  facts.noise_scale =
      training::DescribeNoiseScale(c.fields.noise_scale_min, c.fields.noise_scale_max);
  facts.seed = c.train.seed;
  facts.sample_seed = c.fields.fields.sample_seed;
  facts.start = DescribeStart(a);
  facts.hand_model = c.hand.model;
  facts.train = c.train;
  facts.num_parameters = trainer.num_parameters();
  facts.evaluations = EvaluateSplits(c, model, weights);
  facts.config_path = a.config;
  facts.config_text = ReadText(a.config);
  const fs::path card = c.run.out_dir / "model_card.md";
  std::ofstream(card) << training::ModelCard(facts, run);
  std::cout << "wrote " << weights.string() << " and " << card.string() << "\n";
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
