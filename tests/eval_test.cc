// `toch eval` end to end on a tiny synthetic dataset, and the sequence scorer it is built on;
// `toch train` on the same dataset.

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <string>
#include <vector>

#include "tiny_model.h"
#include "toch/core/metrics.h"
#include "toch/filter/correction_bound.h"
#include "toch/filter/field_fusion.h"
#include "toch/filter/one_euro.h"
#include "toch/filter/training.h"
#include "toch/replay/evaluation.h"
#include "toch/replay/recording.h"

namespace toch {
namespace {

namespace fs = std::filesystem;

constexpr uint64_t kSeed = 5;
/// Sums of a few hundred doubles, compared after a JSON round trip (17 significant digits).
constexpr double kMpjpeTolerance = 1e-9;
/// An exact hand scores exactly 0 and 100, up to floating-point noise.
constexpr double kPerfectTolerance = 1e-9;

const std::vector<std::string> kSets = {"T0.01", "T0.02", "R-low", "R-high", "B", "tracker"};
const std::vector<std::string> kMethods = {
    "raw", "one_euro", "one_euro_pooled", "one_euro_adaptive", "fit_only", "stream", "offline"};
const std::vector<std::string> kMetrics = {"mpjpe_mm", "mpvpe_mm", "iv_cm3",
                                           "ciou_pct", "pen_mm",   "accel_mm"};

fs::path TinyWeights(const fs::path& dir, filter::NetworkVariant variant) {
  return toch::testing::TinyWeights(dir, "eval_test", variant, kSeed);
}

int RunToch(const std::string& command) {
  const std::string line = std::string(TOCH_BIN) + " " + command;
  return std::system(line.c_str());
}

nlohmann::json ReadJson(const fs::path& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

/// The mean over frames of the 21-keypoint MPJPE of the noisy stream, computed directly.
double RawMpjpeMm(const replay::Recording& r) {
  const HandModel& model = HandModel::Default();
  double sum = 0.0;
  for (std::size_t t = 0; t < r.clean.size(); ++t) {
    sum += MpjpeMm(model.Pose(r.noisy[t].hand).keypoints, model.Pose(r.clean[t].hand).keypoints);
  }
  return sum / static_cast<double>(r.clean.size());
}

std::string ReadText(const fs::path& path) {
  std::ifstream in(path);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

fs::path FirstRecording(const fs::path& dir) {
  std::vector<fs::path> paths;
  for (const auto& e : fs::directory_iterator(dir)) paths.push_back(e.path());
  std::sort(paths.begin(), paths.end());
  return paths.at(0);
}

/// A tiny dataset, tiny models and an eval config pointing at them, made once.
class EvalCommandTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    // Per process: ctest may run this suite's tests in parallel processes.
    dir_ = new fs::path(fs::path(::testing::TempDir()) /
                        ("toch_eval_test_" + std::to_string(::getpid())));
    fs::remove_all(*dir_);
    fs::create_directories(*dir_);
    ASSERT_EQ(RunToch("synth --config " TOCH_SOURCE_DIR "/configs/synth_tiny.yaml --out " +
                      (*dir_ / "data").string() + " --render " + (*dir_ / "render").string() +
                      " > " + (*dir_ / "synth.log").string() + " 2>&1"),
              0);
    const fs::path streaming = TinyWeights(*dir_, filter::NetworkVariant::kStreaming);
    const fs::path offline = TinyWeights(*dir_, filter::NetworkVariant::kOffline);
    // The refiner's config, as a live one: `stream` and `fit_only` run it.
    std::ofstream live(*dir_ / "live.yaml");
    live << "input:\n  endpoint: tcp://127.0.0.1:5555\nmodel:\n  streaming: " << streaming.string()
         << "\nrefiner:\n  num_points: 500\nsmoothing:\n  contact_cutoff_scale: 0.25\n"
         << "  min_cutoff_hz: 1.0\n  adaptive: {enabled: false}\n"
         << "bound:\n  floor_m: 0.03\n  noise_multiple: 2.5\nfitter:\n  work_budget_rows: 30000\n";
    live.close();
    std::ofstream config(*dir_ / "eval.yaml");
    config << "stream:\n  config: " << (*dir_ / "live.yaml").string()
           << "\nmodel:\n  offline: " << offline.string()
           << "\noffline:\n  config: " TOCH_SOURCE_DIR "/configs/offline.yaml\n"
           << "targets: " TOCH_SOURCE_DIR "/configs/eval_targets.yaml\n"
           << "one_euro:\n  min_cutoff_hz: [1.0, 4.0]\n  beta: [0.0, 1.0]\n"
           << "  articulation_min_cutoff_hz: [0.0, 2.0]\n"
           << "metrics:\n  iv_frame_stride: 10\n  contact_points: 500\n";
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
    dir_ = nullptr;
  }

  static fs::path* dir_;
};
fs::path* EvalCommandTest::dir_ = nullptr;

TEST_F(EvalCommandTest, ScoresEveryMethodOnEverySetAndWritesTheReports) {
  const fs::path& dir = *dir_;
  const fs::path json = dir / "eval.json", md = dir / "eval.md", plots = dir / "plots";
  ASSERT_EQ(
      RunToch("eval --data " + (dir / "data").string() + " --max-sequences 1 --config " +
              (dir / "eval.yaml").string() + " --json " + json.string() + " --md " + md.string() +
              " --plots " + plots.string() + " > " + (dir / "eval.log").string() + " 2>&1"),
      0);

  const nlohmann::json out = ReadJson(json);
  ASSERT_TRUE(out.contains("sets"));
  EXPECT_TRUE(out.contains("data_seed"));
  EXPECT_TRUE(out.contains("model"));
  ASSERT_TRUE(out["targets"].is_array());
  EXPECT_FALSE(out["targets"].empty());
  for (const std::string& set : kSets) {
    ASSERT_TRUE(out["sets"].contains(set)) << set;
    for (const std::string& method : kMethods) {
      const nlohmann::json& m = out["sets"][set][method];
      EXPECT_FALSE(m.contains("missing")) << set << " " << method << ": " << m.dump();
      for (const std::string& metric : kMetrics) {
        ASSERT_TRUE(m.contains(metric)) << set << " " << method << " " << metric;
        // C-IoU is undefined when no frame has contact in either map; the rest always exist.
        if (metric != "ciou_pct") {
          EXPECT_TRUE(m[metric].is_number()) << set << " " << method << " " << metric;
        }
      }
    }
    // raw's MPJPE is the recording's own.
    const replay::Recording r = replay::ReadRecording(FirstRecording(dir / "data" / "test" / set));
    EXPECT_NEAR(out["sets"][set]["raw"]["mpjpe_mm"].get<double>(), RawMpjpeMm(r), kMpjpeTolerance)
        << set;
    // The One Euro choice comes from the config's grid, the fingers' cut-off included.
    const nlohmann::json& chosen = out["protocol"]["one_euro"]["chosen"][set];
    const double articulation = chosen["articulation_min_cutoff_hz"].get<double>();
    EXPECT_TRUE(articulation == 0.0 || articulation == 2.0) << set << ": " << chosen.dump();
  }

  // The refiner's settings are the live config's, the same on every set, and the report says so.
  const nlohmann::json& stream = out["protocol"]["stream"];
  EXPECT_EQ(stream["config"].get<std::string>(), (dir / "live.yaml").string());
  EXPECT_EQ(stream["contact_cutoff_scale"].get<double>(), 0.25);
  EXPECT_EQ(stream["smoothing"]["min_cutoff_hz"].get<double>(), 1.0);
  EXPECT_TRUE(stream["smoothing"]["adaptive"].is_null());
  EXPECT_EQ(stream["fit_work_budget_rows"].get<std::int64_t>(), 30000);
  EXPECT_EQ(stream["fit_cpu_budget_ms"].get<double>(), 25.0);
  EXPECT_EQ(stream["bound"]["floor_m"].get<double>(), 0.03);
  EXPECT_EQ(stream["bound"]["noise_multiple"].get<double>(), 2.5);
  EXPECT_EQ(stream["bound"]["finger_lever_m"].get<double>(),
            filter::CorrectionBoundOptions{}.finger_lever_m);
  EXPECT_EQ(stream["fusion"]["network_sigma_m"].get<double>(),
            filter::FieldFusionOptions{}.network_sigma_m);
  // One pooled One Euro choice from the grid, tuned on every set's val recordings.
  const nlohmann::json& pooled = out["protocol"]["one_euro"]["pooled"];
  EXPECT_NE(pooled["source"].get<std::string>().find("every set, 6 sequences"), std::string::npos)
      << pooled.dump();
  // Every set counts the fits of the refiners and those that hit the budget.
  for (const std::string& set : kSets) {
    for (const char* method : {"stream", "fit_only"}) {
      const nlohmann::json& t = out["timing"][set][method];
      EXPECT_GE(t["fits"].get<int>(), t["fit_budget_hits"].get<int>()) << set << " " << method;
      EXPECT_GE(t["fit_budget_hits"].get<int>(), t["fit_cpu_guard_hits"].get<int>())
          << set << " " << method;
      EXPECT_GE(t["fits"].get<int>(), t["bounded"].get<int>()) << set << " " << method;
      EXPECT_GT(t["fits"].get<int>(), 0) << set << " " << method;
      // Without a denoiser the observed field is all there is.
      const double share = t["network_share_mean"].get<double>();
      if (std::string(method) == "fit_only") {
        EXPECT_EQ(share, 0.0) << set;
      } else {
        EXPECT_GT(share, 0.0) << set;
      }
      EXPECT_LE(share, 1.0) << set << " " << method;
    }
  }

  // The frames of each phase, pooled per method: as many as the set's frames in all.
  for (const std::string& method : kMethods) {
    const nlohmann::json& phases = out["sets"]["B"][method]["phases"];
    ASSERT_TRUE(phases.is_object()) << method;
    EXPECT_TRUE(phases.contains("approach") && phases.contains("hold")) << phases.dump();
    std::int64_t frames = 0;
    for (const auto& [phase, p] : phases.items()) {
      frames += p["frames"].get<std::int64_t>();
      EXPECT_TRUE(p["mpjpe_mm"].is_number()) << method << " " << phase;
    }
    EXPECT_EQ(frames, out["timing"]["B"][method]["frames"].get<std::int64_t>()) << method;
  }

  const std::string markdown = ReadText(md);
  EXPECT_NE(markdown.find("## By phase"), std::string::npos);
  EXPECT_NE(markdown.find("### B\n\n| phase | frames | raw |"), std::string::npos) << markdown;
  EXPECT_NE(markdown.find("| T0.01 | stream |"), std::string::npos);
  EXPECT_NE(markdown.find("| T0.01 | fit_only |"), std::string::npos);
  EXPECT_NE(markdown.find("the cut-offs multiplied by 0.25 in contact"), std::string::npos)
      << markdown;
  EXPECT_NE(markdown.find("fits that hit the budget"), std::string::npos);
  EXPECT_NE(markdown.find("## Targets"), std::string::npos);
  int contact_images = 0;
  for (const std::string& set : kSets) {
    const cv::Mat image = cv::imread((plots / ("metrics_" + set + ".png")).string());
    EXPECT_FALSE(image.empty()) << set;
    const fs::path contact = plots / ("contact_" + set + ".png");
    if (fs::exists(contact)) {
      EXPECT_FALSE(cv::imread(contact.string()).empty()) << set;
      ++contact_images;
    }
  }
  EXPECT_GT(contact_images, 0);
}

TEST_F(EvalCommandTest, MethodsRunsOnlyTheMethodsNamedAndAnAdaptiveSmoothingIsReported) {
  const fs::path& dir = *dir_;
  std::ofstream live(dir / "live_adaptive.yaml");
  std::string live_text = ReadText(dir / "live.yaml");
  const std::string fixed = "adaptive: {enabled: false}";
  ASSERT_NE(live_text.find(fixed), std::string::npos);
  live << live_text.replace(live_text.find(fixed), fixed.size(),
                            "adaptive: {articulation_rad: 0.04}");
  live.close();
  std::ofstream config(dir / "eval_adaptive.yaml");
  std::string text = ReadText(dir / "eval.yaml");
  text.replace(text.find("live.yaml"), 9, "live_adaptive.yaml");
  config << text;
  config.close();
  const fs::path json = dir / "methods.json";
  ASSERT_EQ(
      RunToch("eval --data " + (dir / "data").string() +
              " --sets B --max-sequences 1 --methods raw,one_euro_adaptive,fit_only --config " +
              (dir / "eval_adaptive.yaml").string() + " --json " + json.string() + " > " +
              (dir / "methods.log").string() + " 2>&1"),
      0)
      << ReadText(dir / "methods.log");
  const nlohmann::json out = ReadJson(json);
  for (const char* method : {"raw", "one_euro_adaptive", "fit_only"}) {
    EXPECT_TRUE(out["sets"]["B"][method]["mpjpe_mm"].is_number()) << method;
  }
  for (const char* method : {"one_euro", "one_euro_pooled", "stream", "offline"}) {
    EXPECT_EQ(out["sets"]["B"][method]["missing"].get<std::string>(), "not run (--methods)")
        << method;
  }
  const nlohmann::json& adaptive = out["protocol"]["stream"]["smoothing"]["adaptive"];
  ASSERT_TRUE(adaptive.is_object()) << out["protocol"]["stream"].dump();
  EXPECT_EQ(adaptive["articulation_rad"].get<double>(), 0.04);
  EXPECT_EQ(adaptive["trans_m"].get<double>(), filter::OneEuroOptions::NoiseAdaptation{}.trans_m);
  EXPECT_TRUE(out["protocol"]["one_euro"]["adaptive"]["reference_noise"].is_object());

  EXPECT_NE(
      RunToch("eval --data " + (dir / "data").string() + " --methods raw,kalman --config " +
              (dir / "eval.yaml").string() + " > " + (dir / "unknown.log").string() + " 2>&1"),
      0);
  const std::string log = ReadText(dir / "unknown.log");
  EXPECT_NE(log.find("unknown method 'kalman'"), std::string::npos) << log;
  EXPECT_NE(log.find("one_euro_adaptive"), std::string::npos) << log;
}

TEST_F(EvalCommandTest, SynthRendersEveryGraspTypeItMadeAndASheet) {
  const nlohmann::json report = ReadJson(*dir_ / "data" / "synth_report.json");
  std::set<std::string> types;
  for (const auto& [split, figures] : report.items()) {
    for (const nlohmann::json& row : figures["by_grasp"]) {
      if (row["grasp"] != "all") types.insert(row["grasp"].get<std::string>());
    }
  }
  ASSERT_FALSE(types.empty());
  std::map<std::string, int> pictures;
  for (const fs::directory_entry& e : fs::directory_iterator(*dir_ / "render")) {
    const std::string name = e.path().stem().string();
    if (name == "sheet") continue;
    const cv::Mat image = cv::imread(e.path().string());
    ASSERT_FALSE(image.empty()) << name;
    EXPECT_EQ(image.cols, 2 * image.rows) << name;  // two square views side by side
    // "<type>_<split>_<index>": the type is all before the last two parts.
    ++pictures[name.substr(0, name.rfind('_', name.rfind('_') - 1))];
  }
  for (const std::string& type : types) {
    EXPECT_GE(pictures[type], 1) << type;
    EXPECT_LE(pictures[type], 3) << type;
  }
  const cv::Mat sheet = cv::imread((*dir_ / "render" / "sheet.png").string());
  ASSERT_FALSE(sheet.empty());
  EXPECT_GT(sheet.rows, 150 * static_cast<int>(types.size()) - 1);  // one row of panels per type
}

TEST(ShippedRefinerTest, ACleanStreamComesBackWithinTwoMillimetresOfItsInput) {
  // Clean test sequences (T0.01 with no noise), through configs/live.yaml and the shipped models
  // as `toch refine` runs them: a stream with no jitter gives the denoiser almost no share.
  const fs::path dir = fs::path(::testing::TempDir()) /
                       ("toch_eval_clean_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::string synth = ReadText(TOCH_SOURCE_DIR "/configs/synth_tiny.yaml");
  for (const auto& [from, to] : std::vector<std::pair<std::string, std::string>>{
           {"    num_sequences: 4\n", "    num_sequences: 0\n"},
           {"    num_sequences: 1\n", "    num_sequences: 0\n"},
           {"    num_sequences: 2\n", "    num_sequences: 3\n"},
           {"  sets: [T0.01, T0.02, R-low, R-high, B, tracker]",
            "  sets: [T0.01]\n  t_low_sigma_m: 0.0"}}) {
    ASSERT_NE(synth.find(from), std::string::npos) << from;
    synth.replace(synth.find(from), from.size(), to);
  }
  std::ofstream(dir / "synth.yaml") << synth;
  ASSERT_EQ(RunToch("synth --config " + (dir / "synth.yaml").string() + " --out " +
                    (dir / "data").string() + " > " + (dir / "synth.log").string() + " 2>&1"),
            0)
      << ReadText(dir / "synth.log");
  const fs::path json = dir / "clean.json";
  ASSERT_EQ(std::system(("cd " TOCH_SOURCE_DIR " && " + std::string(TOCH_BIN) + " eval --data " +
                         (dir / "data").string() + " --sets T0.01 --methods raw,stream --json " +
                         json.string() + " > " + (dir / "eval.log").string() + " 2>&1")
                            .c_str()),
            0)
      << ReadText(dir / "eval.log");
  const nlohmann::json out = ReadJson(json);
  EXPECT_NEAR(out["sets"]["T0.01"]["raw"]["mpjpe_mm"].get<double>(), 0.0, kPerfectTolerance);
  EXPECT_LE(out["sets"]["T0.01"]["stream"]["mpjpe_mm"].get<double>(), 2.0);
  EXPECT_LT(out["timing"]["T0.01"]["stream"]["network_share_mean"].get<double>(), 0.05);
  fs::remove_all(dir);
}

TEST_F(EvalCommandTest, TheCleanStreamAsInputScoresPerfectly) {
  const fs::path& dir = *dir_;
  replay::Recording r = replay::ReadRecording(FirstRecording(dir / "data" / "test" / "T0.01"));
  r.noisy = r.clean;
  r.header.noise_set = "perfect";
  // The object mesh is found in the recording's parent folders: data/objects.
  const fs::path perfect = dir / "data" / "perfect" / "perfect.tochrec";
  fs::create_directories(perfect.parent_path());
  replay::WriteRecording(perfect, r);
  const fs::path json = dir / "perfect.json";
  ASSERT_EQ(RunToch("eval --recordings " + perfect.string() + " --config " +
                    (dir / "eval.yaml").string() + " --json " + json.string() + " > " +
                    (dir / "perfect.log").string() + " 2>&1"),
            0);
  const nlohmann::json raw = ReadJson(json)["sets"]["perfect"]["raw"];
  EXPECT_NEAR(raw["mpjpe_mm"].get<double>(), 0.0, kPerfectTolerance);
  EXPECT_NEAR(raw["mpvpe_mm"].get<double>(), 0.0, kPerfectTolerance);
  EXPECT_NEAR(raw["accel_mm"].get<double>(), 0.0, kPerfectTolerance);
  ASSERT_TRUE(raw["ciou_pct"].is_number()) << "the sequence has contact";
  EXPECT_NEAR(raw["ciou_pct"].get<double>(), 100.0, kPerfectTolerance);
}

/// The first recording of set B of the tiny dataset and a scorer of it over 500 contact points.
struct ScoredRecording {
  ScoredRecording(const fs::path& data, int iv_frame_stride)
      : recording(replay::ReadRecording(FirstRecording(data / "test" / "B"))),
        object(ReadMesh(data / recording.header.object_mesh)),
        scorer(HandModel::Default(), device, object, recording.clean, Options(iv_frame_stride)) {}
  static replay::SequenceScoreOptions Options(int iv_frame_stride) {
    replay::SequenceScoreOptions options;
    options.num_contact_points = 500;
    options.iv_frame_stride = iv_frame_stride;
    return options;
  }
  const replay::Recording recording;
  const RayDevice device;
  const Mesh object;
  replay::SequenceScorer scorer;
};

TEST_F(EvalCommandTest, TheScorerGivesTheCleanHandsPerfectScoresAndTheNoisyOnesNot) {
  ScoredRecording scored(*dir_ / "data", 10);
  const replay::Recording& r = scored.recording;
  replay::SequenceScorer& scorer = scored.scorer;
  std::vector<HandParams> clean, noisy;
  for (const auto& f : r.clean) clean.push_back(f.hand);
  for (const auto& f : r.noisy) noisy.push_back(f.hand);
  const replay::SequenceScores perfect = scorer.Score(clean);
  EXPECT_EQ(perfect.mpjpe_mm.count, static_cast<std::int64_t>(clean.size()));
  EXPECT_EQ(perfect.iv_cm3.count, static_cast<std::int64_t>((clean.size() + 9) / 10));
  EXPECT_NEAR(*perfect.mpjpe_mm.mean(), 0.0, kPerfectTolerance);
  EXPECT_NEAR(*perfect.accel_mm.mean(), 0.0, kPerfectTolerance);
  ASSERT_TRUE(scorer.showcase_frame().has_value());
  EXPECT_NEAR(*perfect.ciou_pct.mean(), 100.0, kPerfectTolerance);
  EXPECT_EQ(perfect.showcase_contact, scorer.showcase_clean_contact());

  const replay::SequenceScores raw = scorer.Score(noisy);
  EXPECT_NEAR(*raw.mpjpe_mm.mean(), RawMpjpeMm(r), kMpjpeTolerance);
  EXPECT_GT(*raw.accel_mm.mean(), 0.0);
  EXPECT_LT(*raw.ciou_pct.mean(), 100.0);
  EXPECT_THROW(scorer.Score(std::vector<HandParams>(clean.size() + 1)), std::invalid_argument);
}

TEST_F(EvalCommandTest, OneFramesScoreIsTheScorersFrameByFrame) {
  ScoredRecording scored(*dir_ / "data", 1);
  const replay::Recording& r = scored.recording;
  replay::SequenceScorer& scorer = scored.scorer;
  std::vector<HandParams> noisy;
  for (const auto& f : r.noisy) noisy.push_back(f.hand);
  const replay::SequenceScores whole = scorer.Score(noisy);
  replay::SequenceScores pooled;
  for (int t = 0; t < scorer.num_frames(); ++t) {
    const replay::FrameScore s = scorer.ScoreFrame(noisy[static_cast<std::size_t>(t)], t, true);
    pooled.mpjpe_mm.sum += s.mpjpe_mm;
    pooled.iv_cm3.sum += s.iv_cm3.value();
    pooled.pen_mm.sum += s.pen_mm;
    if (s.ciou_pct) pooled.ciou_pct.sum += *s.ciou_pct;
    EXPECT_EQ(s.contact.size(), 500u);
    EXPECT_EQ(s.vertices_in_object.rows(), HandModel::Default().num_vertices());
  }
  EXPECT_NEAR(pooled.mpjpe_mm.sum, whole.mpjpe_mm.sum, 1e-9);
  EXPECT_NEAR(pooled.iv_cm3.sum, whole.iv_cm3.sum, 1e-9);
  EXPECT_NEAR(pooled.pen_mm.sum, whole.pen_mm.sum, 1e-9);
  EXPECT_NEAR(pooled.ciou_pct.sum, whole.ciou_pct.sum, 1e-9);
  // The clean hand of a frame is exact there; a frame without IV asked has none.
  const int t = *scorer.showcase_frame();
  const replay::FrameScore clean =
      scorer.ScoreFrame(r.clean[static_cast<std::size_t>(t)].hand, t, false);
  EXPECT_NEAR(clean.mpjpe_mm, 0.0, kPerfectTolerance);
  EXPECT_NEAR(clean.ciou_pct.value(), 100.0, kPerfectTolerance);
  EXPECT_FALSE(clean.iv_cm3.has_value());
  EXPECT_THROW(scorer.ScoreFrame(noisy[0], scorer.num_frames(), false), std::invalid_argument);
}

TEST_F(EvalCommandTest, TheScorerPoolsTheFramesOfEachPhase) {
  ScoredRecording scored(*dir_ / "data", 1);
  const replay::Recording& r = scored.recording;
  replay::SequenceScorer& scorer = scored.scorer;
  std::vector<HandParams> noisy;
  for (const auto& f : r.noisy) noisy.push_back(f.hand);
  const std::vector<replay::Phase> phases =
      replay::FramePhases(r.header, static_cast<std::int64_t>(r.clean.size()));
  ASSERT_EQ(phases.size(), r.clean.size());
  const replay::SequenceScores whole = scorer.Score(noisy, phases);
  EXPECT_TRUE(scorer.Score(noisy).phases.empty());
  ASSERT_GE(whole.phases.size(), 5u);
  replay::PhaseScores sum;
  for (const auto& [name, p] : whole.phases) sum.Add(p);
  EXPECT_EQ(sum.mpjpe_mm.count, whole.mpjpe_mm.count);
  EXPECT_NEAR(sum.mpjpe_mm.sum, whole.mpjpe_mm.sum, 1e-9);
  EXPECT_EQ(sum.ciou_pct.count, whole.ciou_pct.count);
  EXPECT_NEAR(sum.pen_mm.sum, whole.pen_mm.sum, 1e-9);
  // Each phase holds its own frames' scores.
  const replay::PhaseScores& hold = whole.phases.at("hold");
  double hold_sum = 0.0;
  std::int64_t hold_frames = 0;
  for (int t = 0; t < scorer.num_frames(); ++t) {
    if (phases[static_cast<std::size_t>(t)] != replay::Phase::kHold) continue;
    hold_sum += scorer.ScoreFrame(noisy[static_cast<std::size_t>(t)], t, false).mpjpe_mm;
    ++hold_frames;
  }
  EXPECT_EQ(hold.mpjpe_mm.count, hold_frames);
  EXPECT_NEAR(hold.mpjpe_mm.sum, hold_sum, 1e-9);
  // Pooling two sequences pools their phases.
  replay::SequenceScores twice = whole;
  twice.Add(whole);
  EXPECT_EQ(twice.phases.at("hold").mpjpe_mm.count, 2 * hold_frames);
  EXPECT_THROW(scorer.Score(noisy, std::vector<replay::Phase>(phases.size() - 1)),
               std::invalid_argument);
}

/// Runs `toch train` in `dir` (created) on the tiny dataset: two steps of a tiny model, trained
/// on `noise_sets`, with `extra_config` (top-level YAML) prepended, its log in `dir/train.log` and
/// its outputs in `dir/out`, and `extra_args` after the config. Returns the exit status.
int TrainInto(const fs::path& dir, const fs::path& data, const std::string& noise_sets,
              const std::string& extra_config = "", const std::string& extra_args = "") {
  fs::create_directories(dir);
  {
    std::ofstream config(dir / "train.yaml");
    config << extra_config;
    config << "data_dir: " << data.string() << "\nnoise_sets: " << noise_sets
           << "\neval_noise_sets: [B]\nmax_sequences: 1\nout_dir: " << (dir / "out").string()
           << "\nsteps: 2\nval_interval: 1\nval_batches: 1\ncheckpoint_interval: 1\n"
           << "model:\n  encoder_widths: [8, 16]\n  decoder_widths: [16, 8]\n  head_width: 8\n"
           << "  encoder_gru_hidden: 16\n  latent_dim: 8\n  decoder_gru_hidden: 16\n"
           << "  encoder_points: 64\n  query_points: 96\n"
           << "data:\n  object_samples: 500\n"
           << "batch:\n  batch_size: 2\nevaluation:\n  num_points: 500\n";
  }
  return RunToch("train --config " + (dir / "train.yaml").string() + " " + extra_args + " > " +
                 (dir / "train.log").string() + " 2>&1");
}

TEST_F(EvalCommandTest, TrainPoolsTheNoiseSetsItNames) {
  const fs::path dir = *dir_ / "train_pooled";
  ASSERT_EQ(TrainInto(dir, *dir_ / "data", "[B, R-low]"), 0) << ReadText(dir / "train.log");
  const std::string log = ReadText(dir / "train.log");
  // One recording per set (max_sequences 1), pooled into one training and one validation set.
  EXPECT_NE(log.find("train/B+R-low: 2 recordings"), std::string::npos) << log;
  EXPECT_NE(log.find("val/B+R-low: 2 recordings"), std::string::npos) << log;
  EXPECT_TRUE(fs::exists(dir / "out" / "weights.pt"));
  EXPECT_NE(ReadText(dir / "out" / "model_card.md").find("trained on `train/B+R-low`"),
            std::string::npos);
}

/// The row of `card`'s validation-loss table for `step`.
std::string LossRow(const std::string& card, int step) {
  const std::string start = "| " + std::to_string(step) + " | ";
  const size_t at = card.find(start, card.find("## Validation loss"));
  return at == std::string::npos ? "" : card.substr(at, card.find('\n', at) - at);
}

TEST_F(EvalCommandTest, TrainFineTunesFromWeights) {
  const fs::path plain = *dir_ / "train_from_random";
  ASSERT_EQ(TrainInto(plain, *dir_ / "data", "[B]"), 0) << ReadText(plain / "train.log");
  const fs::path weights = plain / "out" / "weights.pt";
  const fs::path tuned = *dir_ / "train_fine_tuned";
  ASSERT_EQ(TrainInto(tuned, *dir_ / "data", "[B]", "", "--init " + weights.string()), 0)
      << ReadText(tuned / "train.log");

  const std::string plain_card = ReadText(plain / "out" / "model_card.md");
  const std::string tuned_card = ReadText(tuned / "out" / "model_card.md");
  EXPECT_NE(plain_card.find("- Start: random parameters"), std::string::npos) << plain_card;
  EXPECT_NE(tuned_card.find("- Start: fine-tuned from the weights `" + weights.string() + "`"),
            std::string::npos)
      << tuned_card;
  // The same seed and batches from other parameters: the first validation differs.
  ASSERT_FALSE(LossRow(plain_card, 1).empty()) << plain_card;
  EXPECT_NE(LossRow(tuned_card, 1), LossRow(plain_card, 1));

  // A fine-tune is not a resumed run, and a missing file is named.
  const fs::path both = *dir_ / "train_init_and_resume";
  EXPECT_NE(TrainInto(both, *dir_ / "data", "[B]", "",
                      "--init " + weights.string() + " --resume " +
                          (plain / "out" / "checkpoint.pt").string()),
            0);
  EXPECT_NE(ReadText(both / "train.log").find("excludes"), std::string::npos)
      << ReadText(both / "train.log");
  const fs::path missing = *dir_ / "train_init_missing";
  EXPECT_NE(TrainInto(missing, *dir_ / "data", "[B]", "", "--init " + (missing / "no.pt").string()),
            0);
  EXPECT_NE(ReadText(missing / "train.log").find("no.pt"), std::string::npos)
      << ReadText(missing / "train.log");
}

/// The row of `log`'s first training report that starts with `| noisy input |`.
std::string NoisyInputRow(const std::string& log) {
  const size_t at = log.find("| noisy input |");
  return at == std::string::npos ? "" : log.substr(at, log.find('\n', at) - at);
}

TEST_F(EvalCommandTest, TrainSmoothsTheNoisyHandOfTheSetsItNames) {
  // A 0.1 Hz cut-off all but freezes the noisy hand, so its field, and the report's row for
  // it, must change; a set that is not named keeps its input as it was.
  const fs::path plain = *dir_ / "train_unsmoothed";
  ASSERT_EQ(TrainInto(plain, *dir_ / "data", "[B]"), 0) << ReadText(plain / "train.log");
  const fs::path smoothed = *dir_ / "train_smoothed";
  ASSERT_EQ(TrainInto(smoothed, *dir_ / "data", "[B]",
                      "input_smoothing:\n  B: {min_cutoff_hz: 0.1, beta: 0.0}\n"),
            0)
      << ReadText(smoothed / "train.log");
  const fs::path other = *dir_ / "train_other_set";
  ASSERT_EQ(TrainInto(other, *dir_ / "data", "[B, R-low]",
                      "input_smoothing:\n  R-low: {min_cutoff_hz: 0.1}\n"),
            0)
      << ReadText(other / "train.log");

  const std::string plain_row = NoisyInputRow(ReadText(plain / "train.log"));
  ASSERT_FALSE(plain_row.empty()) << ReadText(plain / "train.log");
  EXPECT_NE(NoisyInputRow(ReadText(smoothed / "train.log")), plain_row);
  EXPECT_EQ(NoisyInputRow(ReadText(other / "train.log")), plain_row);
  EXPECT_NE(ReadText(smoothed / "out" / "model_card.md").find("Input smoothing"),
            std::string::npos);
  EXPECT_NE(ReadText(smoothed / "out" / "model_card.md").find("B: 0.1 Hz, beta 0"),
            std::string::npos);
}

TEST_F(EvalCommandTest, TrainScalesTheNoiseOfTheTrainSplitOnly) {
  const fs::path plain = *dir_ / "train_noise_as_recorded";
  ASSERT_EQ(TrainInto(plain, *dir_ / "data", "[B]"), 0) << ReadText(plain / "train.log");
  const fs::path scaled = *dir_ / "train_noise_scaled";
  ASSERT_EQ(TrainInto(scaled, *dir_ / "data", "[B]", "train_noise_scale: 3.0\n"), 0)
      << ReadText(scaled / "train.log");

  const std::string plain_card = ReadText(plain / "out" / "model_card.md");
  const std::string scaled_card = ReadText(scaled / "out" / "model_card.md");
  // The first step's training loss is on other input; the evaluation's input is untouched.
  ASSERT_FALSE(LossRow(plain_card, 1).empty()) << plain_card;
  EXPECT_NE(LossRow(scaled_card, 1), LossRow(plain_card, 1));
  EXPECT_EQ(NoisyInputRow(ReadText(scaled / "train.log")),
            NoisyInputRow(ReadText(plain / "train.log")));
  EXPECT_NE(scaled_card.find("Noise scale on `train`: 3"), std::string::npos) << scaled_card;

  // A range draws a scale per recording: neither the recorded noise nor the range's top.
  const fs::path ranged = *dir_ / "train_noise_ranged";
  ASSERT_EQ(TrainInto(ranged, *dir_ / "data", "[B]",
                      "train_noise_scale: 3.0\ntrain_noise_scale_min: 0.0\n"),
            0)
      << ReadText(ranged / "train.log");
  const std::string ranged_card = ReadText(ranged / "out" / "model_card.md");
  EXPECT_NE(LossRow(ranged_card, 1), LossRow(plain_card, 1));
  EXPECT_NE(LossRow(ranged_card, 1), LossRow(scaled_card, 1));
  EXPECT_EQ(NoisyInputRow(ReadText(ranged / "train.log")),
            NoisyInputRow(ReadText(plain / "train.log")));
  EXPECT_NE(ranged_card.find("Noise scale on `train`: 0 to 3, drawn per recording"),
            std::string::npos)
      << ranged_card;
}

/// Runs `toch train` in `dir` as `TrainInto` does and expects it to fail before it trains, its
/// log naming each of `expected`.
void ExpectTrainRefuses(const fs::path& dir, const fs::path& data, const std::string& noise_sets,
                        const std::string& extra_config, const std::vector<std::string>& expected) {
  EXPECT_NE(TrainInto(dir, data, noise_sets, extra_config), 0);
  const std::string log = ReadText(dir / "train.log");
  for (const std::string& what : expected) {
    EXPECT_NE(log.find(what), std::string::npos) << what << " not in: " << log;
  }
  EXPECT_FALSE(fs::exists(dir / "out" / "weights.pt"));
}

TEST_F(EvalCommandTest, TrainRefusesANegativeNoiseScale) {
  ExpectTrainRefuses(*dir_ / "train_noise_negative", *dir_ / "data", "[B]",
                     "train_noise_scale: -1\n", {"train_noise_scale", "must be finite and >= 0"});
}

TEST_F(EvalCommandTest, TrainRefusesANoiseScaleRangeUpsideDown) {
  ExpectTrainRefuses(*dir_ / "train_noise_range_reversed", *dir_ / "data", "[B]",
                     "train_noise_scale: 1.0\ntrain_noise_scale_min: 2.0\n",
                     {"train_noise_scale_min", "at most train_noise_scale"});
}

TEST_F(EvalCommandTest, TrainRefusesInputSmoothingOfASetItDoesNotRead) {
  ExpectTrainRefuses(*dir_ / "train_smoothing_unknown_set", *dir_ / "data", "[B]",
                     "input_smoothing:\n  R-hihg: {beta: 1}\n",
                     {"input_smoothing.R-hihg", "names sets of noise_sets or eval_noise_sets"});
}

TEST_F(EvalCommandTest, TrainRefusesInvalidInputSmoothing) {
  ExpectTrainRefuses(*dir_ / "train_smoothing_invalid", *dir_ / "data", "[B]",
                     "input_smoothing:\n  B: {min_cutoff_hz: -1}\n",
                     {"input_smoothing.B", "min_cutoff_hz"});
}

TEST_F(EvalCommandTest, TrainRefusesAnEmptyListOfNoiseSets) {
  ExpectTrainRefuses(*dir_ / "train_empty", *dir_ / "data", "[]", "",
                     {"noise_sets", "at least one noise set"});
}

}  // namespace
}  // namespace toch
