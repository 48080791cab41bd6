// The training library (training/): the fields of `toch synth` recordings with the noise scale and
// the input smoothing, the training run, and the model card. On a tiny dataset written by the
// real synthesiser, with a tiny network.

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "tiny_model.h"
#include "toch/replay/dataset.h"
#include "toch/training/recording_fields.h"
#include "toch/training/training_run.h"

namespace toch::training {
namespace {

namespace fs = std::filesystem;

/// The noisy fields of every kept frame of `data`, run by run, as one list of sparse fields.
std::vector<filter::SparseField> NoisyFields(const filter::FieldDataset& data) {
  std::vector<filter::SparseField> out;
  for (const filter::FieldRun& run : data.runs()) {
    for (const filter::FieldPair& pair : run.frames) out.push_back(pair.noisy);
  }
  return out;
}

std::vector<filter::SparseField> CleanFields(const filter::FieldDataset& data) {
  std::vector<filter::SparseField> out;
  for (const filter::FieldRun& run : data.runs()) {
    for (const filter::FieldPair& pair : run.frames) out.push_back(pair.clean);
  }
  return out;
}

bool SameFields(const std::vector<filter::SparseField>& a,
                const std::vector<filter::SparseField>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (a[i].index != b[i].index || a[i].d != b[i].d || a[i].y != b[i].y) return false;
  }
  return true;
}

filter::TrainOptions TinyTraining() {
  filter::TrainOptions o = toch::testing::TinyTrainOptions(filter::NetworkVariant::kStreaming, 0);
  o.batch.batch_size = 2;
  return o;
}

class TrainingTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::path(::testing::TempDir()) /
                        ("toch_training_test_" + std::to_string(::getpid())));
    fs::remove_all(*dir_);
    replay::DatasetOptions o;
    o.seed = 5;
    o.train = {2, 1, {"sphere"}};
    o.val = {1, 1, {"bowl"}};
    o.test.num_sequences = 0;
    o.sequence.min_duration_s = 1.5;
    o.sequence.max_duration_s = 2.0;
    o.num_threads = 1;
    std::vector<replay::NoiseSet> sets;
    for (const replay::NoiseSet& s : replay::StandardNoiseSets()) {
      if (s.name == "B" || s.name == "R-low") sets.push_back(s);
    }
    o.noise_sets = sets;
    replay::GenerateDataset(o, HandModel::Default(), *dir_ / "data");
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
  }

  static RecordingFieldsOptions Options() {
    RecordingFieldsOptions o;
    o.data_dir = *dir_ / "data";
    o.fields.object_samples = 400;
    o.fields.window = 10;
    o.fields.stride = 10;
    return o;
  }

  static filter::FieldDataset Load(const RecordingFieldsOptions& o,
                                   const std::vector<std::string>& sets = {"B"},
                                   bool scale_noise = true, const std::string& split = "train") {
    return LoadRecordingFields(o, HandModel::Default(), split, sets, scale_noise);
  }

  static fs::path* dir_;
};

fs::path* TrainingTest::dir_ = nullptr;

TEST(ScaledNoiseTest, ScalesTheDeviationFromTheCleanHandPerCoordinate) {
  HandParams clean, noisy;
  clean.pose[4] = 0.2;
  noisy.pose[4] = 0.5;
  clean.betas[1] = -1.0;
  noisy.betas[1] = 1.0;
  clean.trans = {0.1, 0.2, 0.3};
  noisy.trans = {0.2, 0.2, 0.1};
  noisy.side = Side::kLeft;
  const HandParams none = ScaledNoise(clean, noisy, 0.0);
  EXPECT_EQ(none.pose, clean.pose);
  EXPECT_EQ(none.betas, clean.betas);
  EXPECT_EQ(none.trans, clean.trans);
  EXPECT_EQ(none.side, Side::kLeft);
  const HandParams twice = ScaledNoise(clean, noisy, 2.0);
  EXPECT_DOUBLE_EQ(twice.pose[4], 0.8);
  EXPECT_DOUBLE_EQ(twice.betas[1], 3.0);
  EXPECT_DOUBLE_EQ(twice.trans[0], 0.3);
  EXPECT_DOUBLE_EQ(twice.trans[1], 0.2);
  EXPECT_DOUBLE_EQ(twice.trans[2], -0.1);
}

TEST_F(TrainingTest, PoolsTheNamedSetsOfASplit) {
  int calls = 0;
  long last_total = 0;
  const filter::FieldDataset both = LoadRecordingFields(
      Options(), HandModel::Default(), "train", {"B", "R-low"}, true, [&](long done, long total) {
        ++calls;
        EXPECT_EQ(done, calls);
        last_total = total;
      });
  EXPECT_EQ(calls, 4);
  EXPECT_EQ(last_total, 4);
  const filter::FieldDataset b = Load(Options(), {"B"});
  EXPECT_EQ(both.num_frames_seen(), 2 * b.num_frames_seen());
  EXPECT_GT(b.num_frames(), 0);
  EXPECT_GE(b.num_objects(), 1);
  EXPECT_EQ(b.runs().front().name.rfind("B/", 0), 0u) << b.runs().front().name;

  RecordingFieldsOptions one = Options();
  one.max_sequences = 1;
  const filter::FieldDataset first = Load(one);
  EXPECT_GE(first.runs().size(), 1u);
  EXPECT_LT(first.num_frames_seen(), b.num_frames_seen());
}

TEST_F(TrainingTest, ScaleZeroMakesTheNoisyFieldTheCleanOne) {
  RecordingFieldsOptions none = Options();
  none.noise_scale_min = none.noise_scale_max = 0.0;
  const filter::FieldDataset clean_input = Load(none);
  EXPECT_TRUE(SameFields(NoisyFields(clean_input), CleanFields(clean_input)));

  const filter::FieldDataset recorded = Load(Options());
  EXPECT_FALSE(SameFields(NoisyFields(recorded), CleanFields(recorded)));
  // Off the train split (scale_noise false) the scale does not apply.
  EXPECT_TRUE(SameFields(NoisyFields(Load(none, {"B"}, false)), NoisyFields(recorded)));
  // The targets never change.
  EXPECT_TRUE(SameFields(CleanFields(clean_input), CleanFields(recorded)));
}

TEST_F(TrainingTest, ARangeDrawsEachRecordingsScaleFromItsSeed) {
  RecordingFieldsOptions range = Options();
  range.noise_scale_min = 0.0;
  range.noise_scale_max = 3.0;
  range.noise_scale_seed = 1;
  const auto drawn = NoisyFields(Load(range));
  EXPECT_TRUE(SameFields(drawn, NoisyFields(Load(range))));
  RecordingFieldsOptions top = Options();
  top.noise_scale_min = top.noise_scale_max = 3.0;
  EXPECT_FALSE(SameFields(drawn, NoisyFields(Load(top))));
  range.noise_scale_seed = 2;
  EXPECT_FALSE(SameFields(drawn, NoisyFields(Load(range))));
}

TEST_F(TrainingTest, SmoothsOnlyTheSetsItNames) {
  RecordingFieldsOptions smoothed = Options();
  filter::OneEuroOptions heavy;
  heavy.min_cutoff_hz = 0.5;
  heavy.beta = 0.0;
  smoothed.input_smoothing["B"] = heavy;
  const filter::FieldDataset plain = Load(Options(), {"B", "R-low"});
  const filter::FieldDataset b_smoothed = Load(smoothed, {"B", "R-low"});
  const auto plain_fields = NoisyFields(plain), smoothed_fields = NoisyFields(b_smoothed);
  ASSERT_EQ(plain.runs().size(), b_smoothed.runs().size());
  for (size_t r = 0; r < plain.runs().size(); ++r) {
    const filter::FieldRun& a = plain.runs()[r];
    const filter::FieldRun& b = b_smoothed.runs()[r];
    std::vector<filter::SparseField> fa, fb;
    for (const filter::FieldPair& p : a.frames) fa.push_back(p.noisy);
    for (const filter::FieldPair& p : b.frames) fb.push_back(p.noisy);
    const bool is_b = a.name.rfind("B/", 0) == 0;
    EXPECT_EQ(SameFields(fa, fb), !is_b) << a.name;
  }
}

TEST_F(TrainingTest, RefusesBadOptionsAndMissingRecordings) {
  RecordingFieldsOptions upside_down = Options();
  upside_down.noise_scale_min = 2.0;
  upside_down.noise_scale_max = 1.0;
  EXPECT_EQ(upside_down.Validate().message(),
            "RecordingFieldsOptions::noise_scale_max = 1. Violated constraint: finite and >= "
            "noise_scale_min");
  EXPECT_THROW(Load(upside_down), std::invalid_argument);
  RecordingFieldsOptions negative = Options();
  negative.max_sequences = -1;
  EXPECT_FALSE(negative.Validate().ok());
  try {
    Load(Options(), {"T0.02"});
    ADD_FAILURE() << "a set without recordings loaded";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("T0.02"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("toch synth"), std::string::npos) << e.what();
  }
}

TEST_F(TrainingTest, RunsToItsStepsValidatesAndSavesAndResumes) {
  const filter::FieldDataset train = Load(Options());
  const filter::FieldDataset val = Load(Options(), {"B"}, false, "val");
  ASSERT_GT(train.num_windows(), 0);
  ASSERT_GT(val.num_windows(), 0);
  TrainingRunOptions run;
  run.out_dir = *dir_ / "run";
  run.steps = 3;
  run.val_interval = 2;
  run.val_batches = 1;
  run.checkpoint_interval = 100;
  filter::Trainer trainer(TinyTraining());
  std::vector<std::int64_t> told;
  const TrainingRunResult result =
      RunTraining(trainer, train, val, run, 1, [&](std::int64_t step, const std::string& note) {
        told.push_back(step);
        EXPECT_NE(note.find("loss "), std::string::npos) << note;
      });
  EXPECT_EQ(told, (std::vector<std::int64_t>{1, 2, 3}));
  EXPECT_EQ(result.first_step, 0);
  EXPECT_EQ(result.last_step, 3);
  ASSERT_EQ(result.validations.size(), 2u);
  EXPECT_EQ(result.validations[0].step, 2);
  EXPECT_EQ(result.validations[1].step, 3);
  EXPECT_GT(result.validations[1].val.total, 0.0);
  EXPECT_GT(result.validations[1].train_loss, 0.0);
  ASSERT_TRUE(fs::exists(run.out_dir / "weights.pt"));
  ASSERT_TRUE(fs::exists(run.out_dir / "checkpoint.pt"));

  // A resumed trainer continues from the checkpoint's step; at `steps` already, it takes none.
  filter::Trainer resumed(TinyTraining());
  resumed.LoadCheckpoint(run.out_dir / "checkpoint.pt");
  run.steps = 4;
  const TrainingRunResult more = RunTraining(resumed, train, val, run, 1);
  EXPECT_EQ(more.first_step, 3);
  EXPECT_EQ(more.last_step, 4);
  ASSERT_EQ(more.validations.size(), 1u);
  EXPECT_EQ(more.validations[0].step, 4);
  const TrainingRunResult none = RunTraining(resumed, train, val, run, 1);
  EXPECT_EQ(none.first_step, none.last_step);
  EXPECT_TRUE(none.validations.empty());

  run.val_interval = 0;
  EXPECT_THROW(RunTraining(resumed, train, val, run, 1), std::invalid_argument);
}

TEST_F(TrainingTest, RefusesATrainSplitWithoutWindows) {
  RecordingFieldsOptions far = Options();
  far.fields.max_wrist_distance = 1e-6;
  const filter::FieldDataset empty = Load(far);
  ASSERT_EQ(empty.num_windows(), 0);
  filter::Trainer trainer(TinyTraining());
  TrainingRunOptions run;
  run.out_dir = *dir_ / "empty_run";
  run.steps = 1;
  try {
    RunTraining(trainer, empty, empty, run, 1);
    ADD_FAILURE() << "trained without windows";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("no training windows"), std::string::npos) << e.what();
  }
  EXPECT_EQ(trainer.step(), 0);
}

TEST(ModelCardTest, StatesTheRunItsDataAndItsConfig) {
  ModelCardFacts f;
  f.date = "2026-12-24 09:00 UTC";
  f.data_dir = "data/synth";
  f.train_split = "train";
  f.val_split = "val";
  f.noise_sets = {"B", "R-low"};
  f.train_frames = 90;
  f.train_frames_seen = 100;
  f.train_windows = 7;
  f.train_objects = 3;
  f.input_smoothing = DescribeSmoothing({});
  f.noise_scale = DescribeNoiseScale(0.5, 1.5);
  f.seed = 4;
  f.start = "random parameters (the seed above)";
  f.train = TinyTraining();
  f.num_parameters = 1234;
  f.config_path = "configs/train.yaml";
  f.config_text = "steps: 3\n";
  TrainingRunResult run;
  run.first_step = 1;
  run.last_step = 3;
  run.wall_s = 4.0;
  run.validations.push_back({3, 0.5, {0.25, 0.125, 0.0625, 0.03125}});
  const std::string card = ModelCard(f, run);
  for (const std::string& expected :
       {std::string("# TOCH denoiser: streaming"), std::string("- Date: 2026-12-24 09:00 UTC"),
        std::string("trained on `train/B+R-low` (90 frames kept of 100, 7 windows, 3 objects)"),
        std::string("validated on `val/B+R-low`"), std::string("`smoothing`): none"),
        std::string("Noise scale on `train`: 0.5 to 1.5, drawn per recording"),
        std::string("- Seed: 4 (parameters and batches)"),
        std::string("- Hand model: the embedded default hand"), std::string("- Parameters: 1234"),
        std::string("- Steps: 3 (this run: 2, 4.0 s wall, 2.000 s per step, 1 threads)"),
        std::string("| 3 | 0.5 | 0.25 | 0.125 | 0.0625 | 0.03125 |"),
        std::string("## Config (`configs/train.yaml`)\n\n```yaml\nsteps: 3\n```\n")}) {
    EXPECT_NE(card.find(expected), std::string::npos) << expected << "\n---\n" << card;
  }
  EXPECT_EQ(DescribeNoiseScale(1.5, 1.5), "1.5");
  filter::OneEuroOptions o;
  o.min_cutoff_hz = 4.0;
  o.beta = 0.1;
  o.articulation_min_cutoff_hz = 1.0;
  EXPECT_EQ(DescribeSmoothing({{"R-high", o}}),
            "R-high: 4 Hz, beta 0.1, fingers 1 Hz, speed cut-off 1 Hz");
}

}  // namespace
}  // namespace toch::training
