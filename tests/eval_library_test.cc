// The eval library's pieces: the One Euro tuning on a tiny case, the targets' logic, the report's
// formatting, and the whole benchmark on a tiny dataset synthesised in the test.

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "tiny_model.h"
#include "toch/core/metrics.h"
#include "toch/eval/evaluator.h"
#include "toch/eval/one_euro_tuning.h"
#include "toch/eval/report.h"
#include "toch/eval/targets.h"
#include "toch/replay/dataset.h"
#include "toch/replay/recording.h"

namespace toch::eval {
namespace {

namespace fs = std::filesystem;

constexpr std::int64_t kFrameNs = 33'333'333;

/// A hand at rest whose tracked translation alternates ±`jitter_m` in x about the truth.
TuningSequence JitteredRest(const HandModel& model, double jitter_m, int frames) {
  TuningSequence s;
  HandParams clean;
  clean.trans = {0.1, 0.0, 0.3};
  for (int t = 0; t < frames; ++t) {
    transports::FrameMsg f;
    f.stream = "test";
    f.seq = static_cast<std::uint64_t>(t);
    f.t_ns = t * kFrameNs;
    f.hand = clean;
    f.hand.trans[0] += (t % 2 == 0 ? 1.0 : -1.0) * jitter_m;
    s.noisy.push_back(f);
    s.clean.push_back(model.Pose(clean));
  }
  return s;
}

double MeanMpjpe(const HandModel& model, const TuningSequence& s,
                 const std::vector<HandParams>& hands) {
  double sum = 0.0;
  for (std::size_t t = 0; t < hands.size(); ++t) {
    sum += MpjpeMm(model.Pose(hands[t]).keypoints, s.clean[t].keypoints);
  }
  return sum / static_cast<double>(hands.size());
}

TEST(OneEuroTuning, TheGridIsEnumeratedInItsOrder) {
  OneEuroGrid grid;
  EXPECT_EQ(grid.Points().size(), 8u * 5u * 6u);
  grid.min_cutoffs_hz = {1.0, 2.0};
  grid.betas = {0.0, 0.5};
  grid.articulation_min_cutoffs_hz = {0.0};
  const std::vector<filter::OneEuroOptions> points = grid.Points();
  ASSERT_EQ(points.size(), 4u);
  EXPECT_EQ(points[1].min_cutoff_hz, 1.0);
  EXPECT_EQ(points[1].beta, 0.5);
  EXPECT_EQ(points[2].min_cutoff_hz, 2.0);
  EXPECT_EQ(points[2].beta, 0.0);
  EXPECT_TRUE(grid.Validate().ok());
  grid.betas.clear();
  EXPECT_FALSE(grid.Validate().ok());
  grid.betas = {-1.0};
  EXPECT_FALSE(grid.Validate().ok());
}

TEST(OneEuroTuning, PicksTheCutoffThatRemovesAlternatingJitter) {
  const HandModel& model = HandModel::Default();
  const TuningSequence s = JitteredRest(model, 0.005, 60);
  OneEuroGrid grid;
  grid.min_cutoffs_hz = {16.0, 0.25};
  grid.betas = {0.0};
  grid.articulation_min_cutoffs_hz = {0.0};
  const OneEuroChoice c = TuneOneEuro(model, grid, {s}, "val/test, 1 sequence");
  EXPECT_EQ(c.options.min_cutoff_hz, 0.25);
  EXPECT_EQ(c.source, "val/test, 1 sequence");
  ASSERT_TRUE(c.val_mpjpe_mm.has_value());
  EXPECT_NEAR(*c.val_mpjpe_mm, MeanMpjpe(model, s, RunOneEuro(s.noisy, c.options)), 1e-9);
  std::vector<HandParams> raw;
  for (const transports::FrameMsg& f : s.noisy) raw.push_back(f.hand);
  EXPECT_LT(*c.val_mpjpe_mm, 0.5 * MeanMpjpe(model, s, raw));
}

TEST(OneEuroTuning, RefusesNoSequencesAndStreamsOfOtherLengths) {
  const HandModel& model = HandModel::Default();
  EXPECT_THROW(TuneOneEuro(model, OneEuroGrid{}, {}, ""), std::invalid_argument);
  TuningSequence s = JitteredRest(model, 0.005, 10);
  s.clean.pop_back();
  EXPECT_THROW(TuneOneEuro(model, OneEuroGrid{}, {s}, ""), std::invalid_argument);
  const OneEuroChoice untuned = UntunedOneEuro(OneEuroGrid{}, "no val/B recordings");
  EXPECT_FALSE(untuned.val_mpjpe_mm.has_value());
  EXPECT_NE(untuned.source.find("no val/B recordings"), std::string::npos);
}

/// A report of `sets` where every method ran, each metric of each method set to `value(method)`.
EvalReport ReportWith(const std::vector<std::string>& sets,
                      const std::map<std::string, double>& mpjpe,
                      const std::map<std::string, double>& ciou) {
  EvalReport report;
  report.sets = sets;
  for (const std::string& set : sets) {
    for (const std::string& method : EvalMethods()) {
      MethodResult& r = report.results[set][method];
      r.sequences = 1;
      r.frames = 10;
      if (const auto it = mpjpe.find(method); it != mpjpe.end()) {
        r.scores.mpjpe_mm = {10.0 * it->second, 10};
      }
      if (const auto it = ciou.find(method); it != ciou.end()) {
        r.scores.ciou_pct = {10.0 * it->second, 10};
      }
    }
  }
  return report;
}

TEST(Targets, AreCheckedWithTheirMarginOnTheRequiredSide) {
  const EvalReport report =
      ReportWith({"B"}, {{"raw", 20.0}, {"stream", 12.0}}, {{"raw", 2.0}, {"stream", 10.0}});
  TargetSpec change{
      "B", EvalMetric::kMpjpe, "stream", "raw", TargetQuantity::kChangePercent, "<=", -30.0};
  TargetSpec ratio{"B", EvalMetric::kCiou, "stream", "raw", TargetQuantity::kRatio, ">=", 8.0};
  TargetSpec value{"B", EvalMetric::kMpjpe, "stream", "", TargetQuantity::kValue, "<", 12.5};
  TargetSpec difference{"B", EvalMetric::kMpjpe, "stream", "raw", TargetQuantity::kDifference, "<",
                        0.0};
  const std::vector<TargetResult> r = EvaluateTargets(report, {change, ratio, value, difference});
  ASSERT_EQ(r.size(), 4u);
  // 12 against 20 is -40 %: 10 points past -30.
  EXPECT_NEAR(r[0].measured.value(), -40.0, 1e-12);
  EXPECT_TRUE(r[0].met.value());
  EXPECT_NEAR(r[0].margin.value(), 10.0, 1e-12);
  // 10 / 2 is 5, short of 8 by 3.
  EXPECT_NEAR(r[1].measured.value(), 5.0, 1e-12);
  EXPECT_FALSE(r[1].met.value());
  EXPECT_NEAR(r[1].margin.value(), -3.0, 1e-12);
  EXPECT_TRUE(r[2].met.value());
  EXPECT_NEAR(r[2].margin.value(), 0.5, 1e-12);
  EXPECT_NEAR(r[3].measured.value(), -8.0, 1e-12);
  EXPECT_EQ(r[0].quantity, "MPJPE change vs raw (%)");
  EXPECT_EQ(r[0].target, "B: stream MPJPE change vs raw <= -30 %");
  EXPECT_EQ(r[2].target, "B: stream MPJPE < 12.5 mm");
  EXPECT_EQ(r[3].target, "B: stream MPJPE < raw's");
  EXPECT_EQ(r[0].set, "B");
}

TEST(Targets, WithoutAReferenceAreUndecidedAndSayWhy) {
  EvalReport report =
      ReportWith({"B", "R-low"}, {{"raw", 0.0}, {"stream", 3.0}}, {{"raw", 0.0}, {"stream", 10.0}});
  report.results["R-low"]["offline"].missing = "no weights";
  const TargetSpec offline{
      "*", EvalMetric::kMpjpe, "stream", "offline", TargetQuantity::kChangePercent, "<=", 0.0};
  const TargetSpec ratio{
      "B", EvalMetric::kCiou, "stream", "raw", TargetQuantity::kRatio, ">=", 8.0};
  const TargetSpec undefined{
      "B", EvalMetric::kIv, "stream", "raw", TargetQuantity::kDifference, "<", 0.0};
  const std::vector<TargetResult> r = EvaluateTargets(report, {offline, ratio, undefined});
  // "*" applies to both sets, in the report's order.
  ASSERT_EQ(r.size(), 4u);
  EXPECT_EQ(r[0].set, "B");
  EXPECT_FALSE(r[0].met.has_value());
  EXPECT_EQ(r[0].note, "no frame defines the metric");
  // Any positive C-IoU over a raw 0 meets a ratio floor, with no measured ratio.
  EXPECT_TRUE(r[1].met.value());
  EXPECT_FALSE(r[1].measured.has_value());
  EXPECT_FALSE(r[2].met.has_value());
  EXPECT_EQ(r[3].set, "R-low");
  EXPECT_FALSE(r[3].met.has_value());
  EXPECT_EQ(r[3].note, "offline missing: no weights");
}

TEST(Targets, ASpecNamesWhatIsWrong) {
  TargetSpec spec{"B", EvalMetric::kMpjpe, "stream", "raw", TargetQuantity::kRatio, ">=", 1.0};
  EXPECT_TRUE(spec.Validate().ok());
  spec.op = "=>";
  EXPECT_NE(spec.Validate().message().find("'=>'"), std::string::npos);
  spec.op = ">=";
  spec.reference = "stream";
  EXPECT_NE(spec.Validate().message().find("with itself"), std::string::npos);
  spec.reference = "kalman";
  EXPECT_NE(spec.Validate().message().find("'kalman'"), std::string::npos);
  EXPECT_EQ(TargetQuantityByName("change_pct"), TargetQuantity::kChangePercent);
  EXPECT_FALSE(TargetQuantityByName("percent").has_value());
}

TEST(Report, StatesTheTargetsWithTheirMarginsAndNullsWhatIsMissing) {
  EvalReport report =
      ReportWith({"B"}, {{"raw", 20.0}, {"stream", 12.0}}, {{"raw", 2.0}, {"stream", 10.0}});
  report.results["B"]["offline"].missing = "the offline weights do not exist";
  const std::vector<TargetResult> targets = EvaluateTargets(
      report,
      {{"B", EvalMetric::kMpjpe, "stream", "raw", TargetQuantity::kChangePercent, "<=", -30.0},
       {"B", EvalMetric::kCiou, "stream", "raw", TargetQuantity::kRatio, ">=", 8.0},
       {"B", EvalMetric::kCiou, "stream", "offline", TargetQuantity::kRatio, ">=", 1.0}});
  const std::string md = ToMarkdown(report, targets);
  EXPECT_NE(md.find("## Targets"), std::string::npos);
  EXPECT_NE(md.find("1 met, 1 missed, 1 undecided."), std::string::npos) << md;
  EXPECT_NE(md.find("| B: stream MPJPE change vs raw <= -30 % | MPJPE change vs raw (%) | -40 | "
                    "<= -30 | yes | 10 |"),
            std::string::npos)
      << md;
  EXPECT_NE(md.find("| B | offline | missing: the offline weights do not exist |"),
            std::string::npos);
  EXPECT_EQ(md.find("issue"), std::string::npos);

  const nlohmann::json json = ToJson(report, targets);
  EXPECT_TRUE(json["sets"]["B"]["offline"]["mpjpe_mm"].is_null());
  EXPECT_EQ(json["sets"]["B"]["offline"]["missing"], "the offline weights do not exist");
  EXPECT_DOUBLE_EQ(json["sets"]["B"]["stream"]["mpjpe_mm"].get<double>(), 12.0);
  ASSERT_EQ(json["targets"].size(), 3u);
  EXPECT_DOUBLE_EQ(json["targets"][1]["margin"].get<double>(), -3.0);
  EXPECT_FALSE(json["targets"][1]["met"].get<bool>());
  EXPECT_TRUE(json["targets"][2]["met"].is_null());
}

/// A tiny dataset (one val and one test sequence of noise B) and tiny weights, made once.
class EvaluateTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::path(::testing::TempDir()) /
                        ("toch_eval_library_test_" + std::to_string(::getpid())));
    fs::remove_all(*dir_);
    replay::DatasetOptions o;
    o.seed = 11;
    o.train.num_sequences = 0;
    o.val = {1, 1, {"bowl"}};
    o.test = {1, 1, {"mug"}};
    o.sequence.min_duration_s = 1.5;
    o.sequence.max_duration_s = 2.0;
    o.num_threads = 1;
    std::vector<replay::NoiseSet> sets;
    for (const replay::NoiseSet& s : replay::StandardNoiseSets()) {
      if (s.name == "B") sets.push_back(s);
    }
    o.noise_sets = sets;
    replay::GenerateDataset(o, HandModel::Default(), *dir_ / "data");
    weights_ = new fs::path(toch::testing::TinyWeights(*dir_, "eval_library_test",
                                                       filter::NetworkVariant::kStreaming, 3));
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
    delete weights_;
  }

  static EvalOptions Options() {
    EvalOptions o;
    o.refiner.streaming_weights = *weights_;
    o.num_points = 300;
    o.score.num_contact_points = 300;
    o.score.iv_frame_stride = 10;
    o.one_euro.min_cutoffs_hz = {1.0, 4.0};
    o.one_euro.betas = {0.0};
    o.one_euro.articulation_min_cutoffs_hz = {0.0};
    return o;
  }

  static fs::path* dir_;
  static fs::path* weights_;
};
fs::path* EvaluateTest::dir_ = nullptr;
fs::path* EvaluateTest::weights_ = nullptr;

TEST_F(EvaluateTest, RunsEveryMethodOnTheSameFramesAndReportsWhatCannotRun) {
  const HandModel& model = HandModel::Default();
  const fs::path data = *dir_ / "data";
  EvalInputs inputs;
  inputs.sequences = DatasetSequences(data, "test", {"B", "T0.01"}, 0);
  ASSERT_EQ(inputs.sequences.sets, std::vector<std::string>{"B"});
  ASSERT_EQ(inputs.sequences.sequences.size(), 1u);
  inputs.tuning["B"] = replay::RecordingsIn(data / "val" / "B", 0);
  ASSERT_EQ(inputs.tuning["B"].size(), 1u);
  inputs.missing["offline"] = "not configured in this test";
  std::vector<std::string> progress;
  const EvalReport report = Evaluate(
      model, Options(), inputs,
      [&](const std::string& stage, long done, long total, const std::string&) {
        progress.push_back(stage + " " + std::to_string(done) + "/" + std::to_string(total));
      });
  EXPECT_EQ(progress,
            (std::vector<std::string>{"one_euro tuning 1/3", "one_euro tuning 2/3",
                                      "one_euro tuning 3/3", "eval 1/1"}));

  const replay::Recording rec = replay::ReadRecording(inputs.sequences.sequences[0].path);
  const auto frames = static_cast<std::int64_t>(rec.clean.size());
  double raw_sum = 0.0;
  for (std::size_t t = 0; t < rec.clean.size(); ++t) {
    raw_sum +=
        MpjpeMm(model.Pose(rec.noisy[t].hand).keypoints, model.Pose(rec.clean[t].hand).keypoints);
  }
  const auto& b = report.results.at("B");
  EXPECT_NEAR(*b.at("raw").scores.mpjpe_mm.mean(), raw_sum / static_cast<double>(frames), 1e-9);
  for (const char* method :
       {"raw", "one_euro", "one_euro_pooled", "one_euro_adaptive", "fit_only", "stream"}) {
    EXPECT_TRUE(b.at(method).missing.empty()) << method;
    EXPECT_EQ(b.at(method).frames, frames) << method;
    EXPECT_EQ(b.at(method).scores.mpjpe_mm.count, frames) << method;
  }
  for (const char* method : {"fit_only", "stream"}) {
    std::int64_t statuses = 0;
    for (const auto& [name, n] : b.at(method).statuses) statuses += n;
    EXPECT_EQ(statuses, frames) << method;
    // Every frame past the warm-up is fitted; a fit that hits the budget is counted.
    EXPECT_EQ(b.at(method).fits, frames - Options().refiner.warmup_frames) << method;
    EXPECT_LE(b.at(method).fit_budget_hits, b.at(method).fits) << method;
    EXPECT_LE(b.at(method).fit_cpu_guard_hits, b.at(method).fit_budget_hits) << method;
  }
  // fit_only fits the observed field, stream the denoised one: other hands.
  EXPECT_NE(b.at("fit_only").scores.mpjpe_mm.sum, b.at("stream").scores.mpjpe_mm.sum);
  EXPECT_EQ(b.at("offline").missing, "not configured in this test");
  EXPECT_EQ(b.at("offline").sequences, 0);
  const OneEuroChoice& c = report.protocol.one_euro.at("B");
  EXPECT_TRUE(c.options.min_cutoff_hz == 1.0 || c.options.min_cutoff_hz == 4.0);
  EXPECT_EQ(c.source, "val/B, 1 sequences");
  EXPECT_EQ(report.protocol.one_euro_pooled.source, "val, every set, 1 sequences");
  EXPECT_FALSE(report.protocol.one_euro_pooled.options.adaptation.has_value());
  // The adaptive baseline's choice adapts, at the options' reference noise.
  const OneEuroChoice& adaptive = report.protocol.one_euro_adaptive;
  EXPECT_EQ(adaptive.source, "val, every set, 1 sequences");
  ASSERT_TRUE(adaptive.options.adaptation.has_value());
  EXPECT_EQ(adaptive.options.adaptation->articulation_rad,
            Options().one_euro_adaptation.articulation_rad);
  EXPECT_NE(b.at("one_euro_adaptive").scores.mpjpe_mm.sum, b.at("raw").scores.mpjpe_mm.sum);
  EXPECT_EQ(report.protocol.stream.contact_cutoff_scale, Options().refiner.contact_cutoff_scale);
  ASSERT_EQ(report.sequences.size(), 1u);
  EXPECT_EQ(report.sequences[0].methods.count("offline"), 0u);
}

TEST_F(EvaluateTest, RefusesACausalityBreakingRefinerAndNoSequences) {
  EvalOptions o = Options();
  o.refiner.lookahead = 2;
  EvalInputs inputs;
  inputs.sequences = DatasetSequences(*dir_ / "data", "test", {"B"}, 0);
  EXPECT_THROW(Evaluate(HandModel::Default(), o, inputs), std::invalid_argument);
  EXPECT_THROW(Evaluate(HandModel::Default(), Options(), EvalInputs{}), std::invalid_argument);
}

}  // namespace
}  // namespace toch::eval
