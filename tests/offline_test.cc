#include "toch/filter/offline.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <optional>
#include <random>

#include "toch/core/metrics.h"
#include "toch/core/primitives.h"
#include "toch/filter/training.h"
#include "toch/replay/recording.h"
#include "toch/replay/synth.h"

namespace toch::filter {
namespace {

namespace fs = std::filesystem;

constexpr uint64_t kSeed = 5;
constexpr int kNumPoints = 500;
constexpr double kMirrorTolerance = 1e-6;  // Mirroring is exact up to the solver's arithmetic.
/// The jittered sequence's acceleration must fall at least to this fraction of the raw input's.
constexpr double kJitterReduction = 0.5;
/// The batch fit after a first pass must lower its acceleration to at least this fraction: the
/// field of the first pass's own hands holds each frame where it is, so less goes than above.
constexpr double kFirstPassJitterReduction = 0.9;
/// The transfer's penetration bound, millimetres.
constexpr double kMaxTransferPenetrationMm = 2.0;

fs::path TempDir() {
  const fs::path dir = fs::path(::testing::TempDir()) / "toch_offline_test";
  fs::create_directories(dir);
  return dir;
}

NetworkOptions TinyNetwork() {
  NetworkOptions n;
  n.variant = NetworkVariant::kOffline;
  n.encoder_widths = {8, 16};
  n.encoder_gru_hidden = 16;
  n.latent_dim = 8;
  n.decoder_gru_hidden = 16;
  n.decoder_widths = {16, 8};
  n.head_width = 8;
  n.encoder_points = 64;
  n.query_points = 96;
  return n;
}

/// An untrained offline model: the pipeline's plumbing does not depend on the weights' quality.
fs::path UntrainedWeights() {
  const fs::path path = TempDir() / "untrained.pt";
  if (!fs::exists(path)) {
    TrainOptions o;
    o.network = TinyNetwork();
    o.num_threads = 1;
    o.seed = kSeed;
    Trainer(o).SaveWeights(path);
  }
  return path;
}

Eigen::Isometry3d WorldObject(int t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.3 + 0.01 * t, Vec3d(1, 2, 3).normalized()).toRotationMatrix();
  T.translation() = Vec3d(0.1, 0.2, 0.3) + Vec3d(0.002 * t, 0.0, 0.001 * t);
  return T;
}

/// A right hand hovering just above a 4 cm sphere, palm down, moving and flexing smoothly; the
/// object moves in the world.
std::vector<TrackedFrame> HoverSequence(int frames) {
  std::vector<TrackedFrame> out;
  for (int t = 0; t < frames; ++t) {
    HandParams in_obj;
    in_obj.trans = {0.09 + 0.005 * std::sin(0.1 * t), 0.055 + 0.0005 * t, 0.0};
    for (int j = 1; j < kNumJoints; ++j) in_obj.pose[3 * j + 2] = 0.2 + 0.1 * std::sin(0.1 * t + j);
    TrackedFrame f;
    f.T_world_object = WorldObject(t);
    f.hand = HandModel::Default().Transformed(in_obj, f.T_world_object);
    out.push_back(f);
  }
  return out;
}

/// `frames` with i.i.d. Gaussian jitter on the translation and the pose.
std::vector<TrackedFrame> Jittered(std::vector<TrackedFrame> frames, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  for (TrackedFrame& f : frames) {
    for (double& x : f.hand.trans) x += 0.005 * noise(rng);
    for (double& x : f.hand.pose) x += 0.05 * noise(rng);
  }
  return frames;
}

std::vector<Points3d> Keypoints(const std::vector<HandParams>& hands) {
  std::vector<Points3d> out;
  for (const HandParams& h : hands) out.push_back(HandModel::Default().Pose(h).keypoints);
  return out;
}

OfflineOptions UntrainedOptions() {
  OfflineOptions o;
  o.weights = UntrainedWeights();
  o.window = 20;
  o.stride = 10;
  return o;
}

TEST(OfflineTest, SlidingWindowsCoverEveryFrameWithTheConfiguredStride) {
  EXPECT_EQ(SlidingWindows(100, 30, 15),
            (std::vector<FrameRange>{{0, 30}, {15, 30}, {30, 30}, {45, 30}, {60, 30}, {70, 30}}));
  EXPECT_EQ(SlidingWindows(90, 30, 15),
            (std::vector<FrameRange>{{0, 30}, {15, 30}, {30, 30}, {45, 30}, {60, 30}}));
  EXPECT_EQ(SlidingWindows(12, 30, 15), (std::vector<FrameRange>{{0, 12}}));
  EXPECT_TRUE(SlidingWindows(0, 30, 15).empty());
  EXPECT_THROW(SlidingWindows(10, 30, 31), std::invalid_argument);
}

TEST(OfflineTest, BlendingTakesTheMostCentralWindowOrTheWeightedMean) {
  const auto field = [](float c, float d) {
    DenoisedField f;
    f.c_prob = Eigen::VectorXf::Constant(1, c);
    f.d = Eigen::VectorXf::Constant(1, d);
    f.y = Points3f::Constant(1, 3, d);
    f.queried = {0};
    return f;
  };
  // Windows [0, 4) and [2, 6): frame 2 is central to the second (margin 0 vs 1), frame 3 to both
  // (margin 0 and 1: the second).
  const std::vector<FrameRange> windows = {{0, 4}, {2, 4}};
  std::vector<std::vector<DenoisedField>> outputs(2);
  for (int k = 0; k < 4; ++k) outputs[0].push_back(field(1.0f, 1.0f));
  for (int k = 0; k < 4; ++k) outputs[1].push_back(field(0.5f, 4.0f));
  const std::vector<DenoisedField> central =
      BlendWindows(windows, outputs, 6, WindowBlend::kMostCentral);
  ASSERT_EQ(central.size(), 6u);
  EXPECT_EQ(central[1].d(0), 1.0f);
  EXPECT_EQ(central[2].d(0), 1.0f);  // margin 1 in the first window, 0 in the second
  EXPECT_EQ(central[3].d(0), 4.0f);  // margin 0 in the first, 1 in the second
  const std::vector<DenoisedField> mean = BlendWindows(windows, outputs, 6, WindowBlend::kAverage);
  EXPECT_FLOAT_EQ(mean[2].c_prob(0), 0.75f);
  EXPECT_FLOAT_EQ(mean[2].d(0), (1.0f * 1.0f + 0.5f * 4.0f) / 1.5f);
  EXPECT_FLOAT_EQ(mean[5].d(0), 4.0f);
  EXPECT_EQ(ParseWindowBlend(WindowBlendName(WindowBlend::kAverage)), WindowBlend::kAverage);
}

TEST(OfflineTest, ReturnsOneFramePerInputFrameWithTheConfiguredWindows) {
  const RayDevice device;
  const Mesh sphere = MakeSphere(0.04f, 24, 48);
  const SurfaceSamples samples = SampleSurface(sphere, kNumPoints, kSeed);
  const std::vector<TrackedFrame> frames = Jittered(HoverSequence(50), kSeed);
  const OfflineOptions options = UntrainedOptions();
  const OfflineResult r =
      RefineOffline(HandModel::Default(), device, sphere, samples, frames, options);
  ASSERT_EQ(r.hands.size(), frames.size());
  ASSERT_EQ(r.denoised.size(), frames.size());
  EXPECT_EQ(r.windows, SlidingWindows(50, options.window, options.stride));
  EXPECT_EQ(r.windows.size(), 4u);  // starts 0, 10, 20, 30
  EXPECT_TRUE(r.fit.usable) << r.fit.message;
  EXPECT_EQ(r.fit.num_problems, 1);
  for (size_t i = 0; i < frames.size(); ++i) {
    EXPECT_EQ(r.hands[i].side, Side::kRight);
    EXPECT_EQ(r.denoised[i].size(), kNumPoints);
  }
  EXPECT_GT(r.times.field_ns, 0);
  EXPECT_GT(r.times.network_ns, 0);
  EXPECT_GT(r.times.fit_ns, 0);
  EXPECT_GE(r.times.total_ns, r.times.field_ns + r.times.network_ns + r.times.fit_ns);
}

/// `frames` with capture times every `period_ns`, from 0.
std::vector<TrackedFrame> Timed(std::vector<TrackedFrame> frames, std::int64_t period_ns) {
  for (size_t i = 0; i < frames.size(); ++i)
    frames[i].t_ns = static_cast<std::int64_t>(i) * period_ns;
  return frames;
}

/// A first pass of the causal refiner without its denoiser, which needs no weights.
FirstPassOptions FitOnlyFirstPass() {
  FirstPassOptions f;
  f.refiner.denoise = false;
  f.num_points = kNumPoints;
  f.sample_seed = kSeed;
  return f;
}

/// The first pass is the causal refiner, frame for frame; without the denoiser the batch fit
/// follows the field of the first pass's hands, and its temporal terms smooth what the causal
/// pass left.
TEST(OfflineTest, AFirstPassIsTheCausalRefinerAndTheBatchFitSmoothsItsOutput) {
  const RayDevice device;
  const Mesh sphere = MakeSphere(0.04f, 24, 48);
  const SurfaceSamples samples = SampleSurface(sphere, kNumPoints, kSeed);
  const std::vector<TrackedFrame> frames =
      Timed(Jittered(HoverSequence(60), kSeed + 7), 33'333'333);
  OfflineOptions options = UntrainedOptions();
  options.first_pass = FitOnlyFirstPass();
  options.denoise = false;
  const OfflineResult r =
      RefineOffline(HandModel::Default(), device, sphere, samples, frames, options);

  ObjectLibrary objects(device);
  objects.Add("sphere", sphere, kNumPoints, kSeed);
  Refiner refiner(HandModel::Default(), device, objects, options.first_pass->refiner);
  ASSERT_EQ(r.first_pass.size(), frames.size());
  for (size_t i = 0; i < frames.size(); ++i) {
    StreamFrame f;
    f.seq = i;
    f.t_ns = frames[i].t_ns;
    f.hand = frames[i].hand;
    f.object_id = "sphere";
    f.T_world_object = frames[i].T_world_object;
    const std::vector<RefinedFrame> out = refiner.Push(f);
    ASSERT_EQ(out.size(), 1u);
    EXPECT_EQ(out.front().hand.pose, r.first_pass[i].pose) << "frame " << i;
    EXPECT_EQ(out.front().hand.trans, r.first_pass[i].trans) << "frame " << i;
  }

  ASSERT_TRUE(r.fit.usable) << r.fit.message;
  ASSERT_EQ(r.hands.size(), frames.size());
  EXPECT_TRUE(r.windows.empty());  // No denoiser ran.
  ASSERT_EQ(r.denoised.size(), frames.size());
  // The field fitted is the first pass's hands' own, as the object's frame sees them.
  FieldComputer computer(device, sphere, HandModel::Default().data().faces,
                         HandModel::Default().data().v_template);
  for (size_t i : {size_t{10}, size_t{40}}) {
    const HandParams in_obj =
        HandModel::Default().Transformed(r.first_pass[i], frames[i].T_world_object.inverse());
    const TochField own = computer.Compute(samples.points, samples.normals,
                                           HandModel::Default().Pose(in_obj).vertices);
    const DenoisedField expected = DenoisedField::FromField(own);
    EXPECT_TRUE(r.denoised[i].c_prob.isApprox(expected.c_prob)) << "frame " << i;
    EXPECT_NEAR((r.denoised[i].d - expected.d).cwiseAbs().maxCoeff(), 0.0, 1e-5) << "frame " << i;
  }
  const double first_jitter = JitterMmPerFrameSq(Keypoints(r.first_pass));
  const double jitter = JitterMmPerFrameSq(Keypoints(r.hands));
  EXPECT_LT(jitter, kFirstPassJitterReduction * first_jitter);
  EXPECT_GT(r.times.first_pass_ns, 0);
  std::cout << "[ first pass ] jitter " << first_jitter << " -> " << jitter << " mm/frame^2\n";
}

TEST(OfflineTest, AFirstPassRefusesTimesThatDoNotIncrease) {
  const RayDevice device;
  const Mesh sphere = MakeSphere(0.04f, 24, 48);
  const SurfaceSamples samples = SampleSurface(sphere, kNumPoints, kSeed);
  OfflineOptions options = UntrainedOptions();
  options.first_pass = FitOnlyFirstPass();
  const std::vector<TrackedFrame> untimed = HoverSequence(10);  // Every t_ns 0.
  try {
    RefineOffline(HandModel::Default(), device, sphere, samples, untimed, options);
    ADD_FAILURE() << "frames without capture times were accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("frame 1's capture time (0 ns) does not follow frame 0's"),
              std::string::npos)
        << e.what();
  }
}

/// Without correspondences the batch fit is the tracker prior against the temporal terms: it
/// smooths the jitter. Both the joint problem and the windowed one do.
TEST(OfflineTest, BatchFitSmoothnessReducesTheAccelerationOfAJitteredSequence) {
  const RayDevice device;
  constexpr int kFrames = 90;
  const std::vector<TrackedFrame> clean = HoverSequence(kFrames);
  const std::vector<TrackedFrame> noisy = Jittered(clean, kSeed + 1);
  std::vector<HandParams> observed, truth;
  for (int t = 0; t < kFrames; ++t) {
    observed.push_back(
        HandModel::Default().Transformed(noisy[t].hand, noisy[t].T_world_object.inverse()));
    truth.push_back(
        HandModel::Default().Transformed(clean[t].hand, clean[t].T_world_object.inverse()));
  }
  PredictedField empty;
  empty.points = Points3f::Zero(0, 3);
  empty.normals = Points3f::Zero(0, 3);
  empty.contact_probability = Eigen::VectorXf::Zero(0);
  empty.distance = Eigen::VectorXf::Zero(0);
  empty.hand_points = Points3f::Zero(0, 3);
  const std::vector<PredictedField> fields(kFrames, empty);
  const double raw_jitter = JitterMmPerFrameSq(Keypoints(observed));
  const double raw_error = AccelerationErrorMmPerFrameSq(Keypoints(observed), Keypoints(truth));
  for (int window : {0, 30}) {
    SequenceFitOptions o;
    o.window = window;
    const SequenceFitResult r =
        SequenceFitter(HandModel::Default(), device, o).Fit(fields, observed);
    ASSERT_TRUE(r.usable) << r.message;
    ASSERT_EQ(r.params.size(), observed.size());
    EXPECT_EQ(r.num_problems, window == 0 ? 1 : 5);
    const double jitter = JitterMmPerFrameSq(Keypoints(r.params));
    const double error = AccelerationErrorMmPerFrameSq(Keypoints(r.params), Keypoints(truth));
    EXPECT_LT(jitter, kJitterReduction * raw_jitter) << "window " << window;
    EXPECT_LT(error, kJitterReduction * raw_error) << "window " << window;
    EXPECT_LT(r.final_cost, r.initial_cost);
    std::cout << "[ batch fit ] window " << window << ": jitter " << raw_jitter << " -> " << jitter
              << " mm/frame^2, accel error " << raw_error << " -> " << error << ", " << r.iterations
              << " iterations, " << 1e-6 * r.time_ns << " ms\n";
  }
}

/// The exact TOCH fields of `hands` (object's frame) on 1000 samples of `object`, as a denoiser
/// that made no error would give them.
std::vector<PredictedField> ExactFields(const RayDevice& device, const Mesh& object,
                                        const std::vector<HandParams>& hands) {
  const SurfaceSamples samples = SampleSurface(object, 1000, kSeed);
  FieldComputer computer(device, object, HandModel::Default().data().faces,
                         HandModel::Default().data().v_template);
  std::vector<PredictedField> fields;
  for (const HandParams& hand : hands) {
    const TochField f =
        computer.Compute(samples.points, samples.normals, HandModel::Default().Pose(hand).vertices);
    PredictedField p;
    p.points = samples.points;
    p.normals = samples.normals;
    p.contact_probability = Eigen::VectorXf::Zero(f.size());
    for (int i = 0; i < f.size(); ++i) p.contact_probability(i) = f.c[i];
    p.distance = f.d;
    p.hand_points = f.y;
    fields.push_back(p);
  }
  return fields;
}

/// Fitted to the exact fields of the clean hands, the batch fit moves the jittered hands toward
/// the clean ones.
TEST(OfflineTest, BatchFitToExactFieldsRecoversTheCleanHands) {
  const RayDevice device;
  constexpr int kFrames = 30;
  const Mesh sphere = MakeSphere(0.04f, 24, 48);
  const std::vector<TrackedFrame> clean = HoverSequence(kFrames);
  const std::vector<TrackedFrame> noisy = Jittered(clean, kSeed + 4);
  std::vector<HandParams> observed, truth;
  for (int t = 0; t < kFrames; ++t) {
    observed.push_back(
        HandModel::Default().Transformed(noisy[t].hand, noisy[t].T_world_object.inverse()));
    truth.push_back(
        HandModel::Default().Transformed(clean[t].hand, clean[t].T_world_object.inverse()));
  }
  const std::vector<PredictedField> fields = ExactFields(device, sphere, truth);
  const SequenceFitResult r = SequenceFitter(HandModel::Default(), device).Fit(fields, observed);
  ASSERT_TRUE(r.usable) << r.message;
  EXPECT_EQ(r.num_rejected, 0);

  // The deviation guard: with a bound below the correction every frame keeps the tracker's.
  SequenceFitOptions strict;
  strict.max_deviation_m = 1e-6;
  const SequenceFitResult guarded =
      SequenceFitter(HandModel::Default(), device, strict).Fit(fields, observed);
  ASSERT_TRUE(guarded.usable) << guarded.message;
  EXPECT_EQ(guarded.num_rejected, kFrames);
  for (int t = 0; t < kFrames; ++t) EXPECT_EQ(guarded.params[t].pose, observed[t].pose) << t;

  double raw = 0.0, fitted = 0.0;
  for (int t = 0; t < kFrames; ++t) {
    const Points3d gt = HandModel::Default().Pose(truth[t]).keypoints;
    raw += MpjpeMm(HandModel::Default().Pose(observed[t]).keypoints, gt) / kFrames;
    fitted += MpjpeMm(HandModel::Default().Pose(r.params[t]).keypoints, gt) / kFrames;
  }
  std::cout << "[ exact fields ] MPJPE " << raw << " -> " << fitted << " mm, "
            << r.num_correspondences << " correspondences, " << 1e-6 * r.time_ns << " ms\n";
  EXPECT_LT(fitted, kJitterReduction * raw);
}

TEST(OfflineTest, AMirroredSequenceGivesTheMirroredResult) {
  const RayDevice device;
  const Mesh sphere = MakeSphere(0.04f, 24, 48);
  Mesh mirrored_sphere = sphere;
  mirrored_sphere.vertices.col(0) = -mirrored_sphere.vertices.col(0);
  mirrored_sphere.faces.col(1).swap(mirrored_sphere.faces.col(2));
  const std::vector<TrackedFrame> right = Jittered(HoverSequence(24), kSeed + 2);
  std::vector<TrackedFrame> left = right;
  const Eigen::Matrix3d M = Eigen::Vector3d(-1, 1, 1).asDiagonal();
  for (TrackedFrame& f : left) {
    f.hand = Mirrored(f.hand);
    f.T_world_object.linear() = M * f.T_world_object.linear() * M;
    f.T_world_object.translation() = M * f.T_world_object.translation();
  }
  OfflineRefiner refiner(HandModel::Default(), device, UntrainedOptions());
  const OfflineResult a = refiner.Run(sphere, SampleSurface(sphere, kNumPoints, kSeed), right);
  const OfflineResult b =
      refiner.Run(mirrored_sphere, SampleSurface(mirrored_sphere, kNumPoints, kSeed), left);
  ASSERT_EQ(a.hands.size(), b.hands.size());
  ASSERT_TRUE(a.fit.usable && b.fit.usable);
  EXPECT_EQ(a.fit.num_correspondences, b.fit.num_correspondences);
  for (size_t t = 0; t < a.hands.size(); ++t) {
    EXPECT_EQ(b.hands[t].side, Side::kLeft);
    const HandParams back = Mirrored(b.hands[t]);
    for (int i = 0; i < kNumPose; ++i)
      EXPECT_NEAR(back.pose[i], a.hands[t].pose[i], kMirrorTolerance);
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(back.trans[i], a.hands[t].trans[i], kMirrorTolerance);
  }
}

/// The shared shape follows the fields, and the prior toward the tracker's mean shape holds it
/// there: the fields are those of the mean hand, the tracker's frames carry another shape.
TEST(OfflineTest, TheShapePriorHoldsTheSharedShapeAtTheTrackersMean) {
  const RayDevice device;
  constexpr int kFrames = 20;
  const Mesh sphere = MakeSphere(0.04f, 24, 48);
  const std::vector<TrackedFrame> clean = HoverSequence(kFrames);
  std::vector<HandParams> truth, observed;
  for (int t = 0; t < kFrames; ++t) {
    truth.push_back(
        HandModel::Default().Transformed(clean[t].hand, clean[t].T_world_object.inverse()));
    HandParams h = truth.back();
    h.betas[0] = t % 2 == 0 ? 1.0 : 2.0;  // The tracker's mean shape: 1.5.
    h.betas[1] = -1.0;
    observed.push_back(h);
  }
  const std::vector<PredictedField> fields = ExactFields(device, sphere, truth);
  const auto fitted_shape = [&](double prior_shape_weight) {
    SequenceFitOptions o;
    o.prior_shape_weight = prior_shape_weight;
    const SequenceFitResult r =
        SequenceFitter(HandModel::Default(), device, o).Fit(fields, observed);
    EXPECT_TRUE(r.usable) << r.message;
    for (const HandParams& h : r.params) EXPECT_EQ(h.betas, r.params.front().betas);
    return Eigen::Map<const Eigen::VectorXd>(r.params.front().betas.data(), kNumBetas).eval();
  };
  Eigen::VectorXd trackers_mean = Eigen::VectorXd::Zero(kNumBetas);
  trackers_mean(0) = 1.5;
  trackers_mean(1) = -1.0;
  const Eigen::VectorXd free = fitted_shape(0.0);
  const Eigen::VectorXd held = fitted_shape(1e4);
  std::cout << "[ shape prior ] |beta|: tracker's mean " << trackers_mean.norm() << ", free "
            << free.norm() << "; |beta - tracker's mean|: held " << (held - trackers_mean).norm()
            << "\n";
  // Free, the shape moves most of the way to the fields' mean hand; held, it stays.
  EXPECT_LT(free.norm(), 0.2 * trackers_mean.norm());
  EXPECT_LT((held - trackers_mean).norm(), 0.01 * trackers_mean.norm());
}

TEST(OfflineTest, OptionsAreValidated) {
  EXPECT_TRUE(OfflineOptions{}.Validate().ok());
  OfflineOptions o;
  o.stride = 31;
  EXPECT_EQ(o.Validate().message(),
            "OfflineOptions::stride = 31. Violated constraint: 1 <= stride <= window");
  o = OfflineOptions{};
  o.fit.window = 10;
  o.fit.stride = 0;
  EXPECT_FALSE(o.Validate().ok());
  o = OfflineOptions{};
  o.fit.correspondence_weight = 0.0;
  EXPECT_NE(o.Validate().message().find("SequenceFitOptions::correspondence_weight"),
            std::string::npos);
  EXPECT_THROW(OfflineRefiner(HandModel::Default(), RayDevice(), o), std::invalid_argument);
  o = OfflineOptions{};
  o.fit.prior_shape_weight = -1.0;
  EXPECT_NE(o.Validate().message().find("SequenceFitOptions::prior_shape_weight"),
            std::string::npos);
  o = OfflineOptions{};
  o.first_pass = FirstPassOptions{};
  o.first_pass->refiner.lookahead = 2;
  EXPECT_NE(o.Validate().message().find("FirstPassOptions::refiner.lookahead = 2"),
            std::string::npos)
      << o.Validate().message();
  o.first_pass->refiner.lookahead = 0;
  o.first_pass->num_points = 0;
  EXPECT_NE(o.Validate().message().find("FirstPassOptions::num_points = 0"), std::string::npos);
}

// --- CLI round trip ---------------------------------------------------------------------------

/// The `toch` binary: `$TOCH_BIN`, else `apps/toch` of the build tree this test runs from.
std::optional<fs::path> TochBinary() {
  if (const char* env = std::getenv("TOCH_BIN"); env != nullptr && *env != '\0')
    return fs::path(env);
  const fs::path sibling =
      fs::read_symlink("/proc/self/exe").parent_path().parent_path() / "apps" / "toch";
  if (fs::exists(sibling)) return sibling;
  return std::nullopt;
}

transports::FrameMsg ToMessage(const TrackedFrame& f, std::uint64_t seq, const std::string& id) {
  transports::FrameMsg m;
  m.stream = "offline_test";
  m.seq = seq;
  m.t_ns = static_cast<std::int64_t>(seq) * 33'333'333;
  m.hand = f.hand;
  m.object.id = id;
  const Eigen::Quaterniond q(f.T_world_object.linear());
  m.object.q_wxyz = {q.w(), q.x(), q.y(), q.z()};
  for (int a = 0; a < 3; ++a) m.object.t[a] = f.T_world_object.translation()(a);
  return m;
}

TEST(OfflineTest, CliRoundTripWritesAReadableRecording) {
  const std::optional<fs::path> toch = TochBinary();
  if (!toch) GTEST_SKIP() << "no toch binary (build the `toch` target or set TOCH_BIN)";
  const fs::path root = TempDir() / "dataset";
  fs::create_directories(root / "objects");
  fs::create_directories(root / "test" / "B");
  const Mesh sphere = MakeSphere(0.04f, 24, 48);
  WriteMesh(root / "objects" / "sphere.ply", sphere);
  replay::Recording rec;
  rec.header.object_id = "sphere";
  rec.header.object_mesh = "objects/sphere.ply";
  rec.header.object_num_vertices = sphere.num_vertices();
  rec.header.object_num_faces = sphere.num_faces();
  rec.header.noise_set = "B";
  rec.header.source = "offline_test";
  const std::vector<TrackedFrame> clean = HoverSequence(40);
  const std::vector<TrackedFrame> noisy = Jittered(clean, kSeed + 3);
  for (size_t i = 0; i < clean.size(); ++i) {
    rec.clean.push_back(ToMessage(clean[i], i, "sphere"));
    rec.noisy.push_back(ToMessage(noisy[i], i, "sphere"));
  }
  const fs::path in = root / "test" / "B" / "seq.tochrec";
  const fs::path out = root / "test" / "toch_offline" / "seq.tochrec";
  replay::WriteRecording(in, rec);
  const fs::path config = TempDir() / "offline.yaml";
  std::ofstream(config) << "model:\n  weights: " << UntrainedWeights().string()
                        << "\nfirst_pass:\n  config: \"\"\ndenoiser:\n  enabled: true"
                        << "\nsampling:\n  num_points: " << kNumPoints << "\n";
  const std::string command = toch->string() + " refine-offline " + in.string() + " --out " +
                              out.string() + " --config " + config.string() + " 2>&1";
  ASSERT_EQ(std::system(command.c_str()), 0) << command;

  const replay::Recording back = replay::ReadRecording(out);
  ASSERT_EQ(back.noisy.size(), rec.noisy.size());
  ASSERT_EQ(back.clean.size(), rec.clean.size());
  EXPECT_NE(back.header.source.find("refine-offline"), std::string::npos) << back.header.source;
  EXPECT_EQ(back.header.object_mesh, rec.header.object_mesh);
  for (size_t i = 0; i < rec.noisy.size(); ++i) {
    EXPECT_EQ(back.noisy[i].seq, rec.noisy[i].seq);
    EXPECT_EQ(back.noisy[i].t_ns, rec.noisy[i].t_ns);
    EXPECT_EQ(back.clean[i].hand.pose, rec.clean[i].hand.pose);  // the ground truth is kept
  }
  EXPECT_NE(back.noisy[5].hand.pose, rec.noisy[5].hand.pose);  // the tracker's frames are replaced
}

// --- Grasp transfer ---------------------------------------------------------------------------

/// A closed cylinder about z, centred at the origin: `segments` sides and two fan caps.
Mesh MakeCylinder(float radius, float half_height, int segments) {
  Mesh m;
  m.vertices.resize(2 * segments + 2, 3);
  for (int k = 0; k < segments; ++k) {
    const float a = 2.0f * static_cast<float>(M_PI) * k / segments;
    m.vertices.row(k) << radius * std::cos(a), radius * std::sin(a), -half_height;
    m.vertices.row(segments + k) << radius * std::cos(a), radius * std::sin(a), half_height;
  }
  const int bottom = 2 * segments, top = 2 * segments + 1;
  m.vertices.row(bottom) << 0.0f, 0.0f, -half_height;
  m.vertices.row(top) << 0.0f, 0.0f, half_height;
  m.faces.resize(4 * segments, 3);
  for (int k = 0; k < segments; ++k) {
    const int n = (k + 1) % segments;
    m.faces.row(4 * k) << k, n, segments + n;
    m.faces.row(4 * k + 1) << k, segments + n, segments + k;
    m.faces.row(4 * k + 2) << top, segments + k, segments + n;
    m.faces.row(4 * k + 3) << bottom, n, k;
  }
  return m;
}

std::vector<TrackedFrame> ToTracked(const std::vector<transports::FrameMsg>& frames) {
  std::vector<TrackedFrame> out;
  for (const transports::FrameMsg& m : frames) {
    TrackedFrame f;
    f.hand = m.hand;
    f.T_world_object.linear() = Eigen::Quaterniond(m.object.q_wxyz[0], m.object.q_wxyz[1],
                                                   m.object.q_wxyz[2], m.object.q_wxyz[3])
                                    .normalized()
                                    .toRotationMatrix();
    f.T_world_object.translation() = Vec3d(m.object.t[0], m.object.t[1], m.object.t[2]);
    out.push_back(f);
  }
  return out;
}

/// Synthetic right-hand grasps of `object` (replay/synth.h), short ones.
std::vector<replay::SyntheticSequence> Grasps(const RayDevice& device, const Mesh& object,
                                              int count, uint64_t seed) {
  replay::SequenceSynthesizer::Options o;
  o.min_duration_s = 1.0;
  o.max_duration_s = 1.4;
  o.left_hand_probability = 0.0;
  for (replay::GraspTypeOptions& g : o.grasp_types) g.weight = 0.0;
  o.grasp_types[static_cast<std::size_t>(replay::GraspType::kMediumWrap)].weight = 1.0;
  o.grasp_types[static_cast<std::size_t>(replay::GraspType::kLargeWrap)].weight = 1.0;
  const replay::SequenceSynthesizer synth(HandModel::Default(), o);
  const replay::GraspTarget target(device, {"cylinder", "cylinder", object});
  std::vector<replay::SyntheticSequence> out;
  for (uint64_t s = seed; static_cast<int>(out.size()) < count && s < seed + 10 * count; ++s) {
    if (auto g = synth.Generate(target, "grasp", s)) out.push_back(std::move(*g));
  }
  return out;
}

/// The grasp sequence of `object` that the transfer tests start from: a power grasp, clean.
std::vector<TrackedFrame> SourceGrasp(const RayDevice& device, const Mesh& object, uint64_t seed) {
  const std::vector<replay::SyntheticSequence> grasps = Grasps(device, object, 1, seed);
  return grasps.empty() ? std::vector<TrackedFrame>{} : ToTracked(grasps.front().frames);
}

/// The transfer's plumbing, with an untrained model (so nothing here depends on what a model has
/// learnt). What it shows: (1) the source's fields are encoded at the source's points and decoded
/// at the target's: transferring to the source object itself gives exactly the offline refiner's
/// denoised fields; (2) on a wider cylinder the decoder is queried at the target's points within
/// the model's query radius of the source's correspondences, and nowhere else; (3) the result is
/// one fitted hand per frame whose reported field is that hand's own field on the target. It does
/// not show that a transferred grasp keeps contact: an untrained (or briefly trained) model's
/// decoded field is meaningless (a tiny model trained for 1500 steps on cylinder grasps still
/// predicts no point within 2 mm of the hand), so contact and penetration are asserted with the
/// shipped model below.
TEST(OfflineTest, TransferEncodesAtTheSourceAndDecodesAtTheTargetsPoints) {
  const RayDevice device;
  const Mesh source = MakeCylinder(0.03f, 0.06f, 64);
  const Mesh target = MakeCylinder(0.033f, 0.06f, 64);
  ASSERT_TRUE(IsClosedAndOriented(source) && IsClosedAndOriented(target));
  const std::vector<TrackedFrame> frames = SourceGrasp(device, source, kSeed);
  ASSERT_FALSE(frames.empty());
  const SurfaceSamples source_samples = SampleSurface(source, kNumPoints, kSeed);
  const SurfaceSamples target_samples = SampleSurface(target, 2 * kNumPoints, kSeed + 1);
  OfflineOptions options = UntrainedOptions();
  options.fit.penetration_weight = 100.0;
  OfflineRefiner refiner(HandModel::Default(), device, options);

  const OfflineResult same = refiner.Run(source, source_samples, frames);
  const TransferResult self =
      refiner.Transfer(source, source_samples, frames, source, source_samples);
  ASSERT_EQ(self.decoded.size(), frames.size());
  for (size_t t = 0; t < frames.size(); ++t) {
    EXPECT_EQ(self.decoded[t].queried, same.denoised[t].queried) << t;
    EXPECT_EQ(self.decoded[t].c_prob, same.denoised[t].c_prob) << t;
    EXPECT_EQ(self.decoded[t].d, same.denoised[t].d) << t;
  }

  const TransferResult r = refiner.Transfer(source, source_samples, frames, target, target_samples);
  ASSERT_EQ(r.hands.size(), frames.size());
  ASSERT_EQ(r.decoded.size(), frames.size());
  ASSERT_EQ(r.fitted.size(), frames.size());
  EXPECT_TRUE(r.fit.usable) << r.fit.message;
  FieldComputer source_field(device, source, HandModel::Default().data().faces,
                             HandModel::Default().data().v_template);
  FieldComputer target_field(device, target, HandModel::Default().data().faces,
                             HandModel::Default().data().v_template);
  const double radius = ReadNetworkOptions(options.weights).query_radius;
  int queried = 0;
  for (size_t t = 0; t < frames.size(); ++t) {
    const HandParams in_obj =
        HandModel::Default().Transformed(frames[t].hand, frames[t].T_world_object.inverse());
    const TochField f = source_field.Compute(source_samples.points, source_samples.normals,
                                             HandModel::Default().Pose(in_obj).vertices);
    ASSERT_EQ(r.decoded[t].size(), target_samples.size());
    std::vector<uint8_t> is_queried(target_samples.size(), 0);
    for (int i : r.decoded[t].queried) is_queried[i] = 1;
    for (int i = 0; i < target_samples.size(); ++i) {
      double nearest = std::numeric_limits<double>::infinity();
      for (int j = 0; j < f.size(); ++j) {
        if (f.c[j]) {
          nearest = std::min<double>(
              nearest, (target_samples.points.row(i) - source_samples.points.row(j)).norm());
        }
      }
      // The region's grid is exact up to float rounding at the radius.
      if (std::abs(nearest - radius) > 1e-6) {
        EXPECT_EQ(is_queried[i] == 1, nearest < radius) << t;
      }
      if (!is_queried[i]) {
        EXPECT_EQ(r.decoded[t].c_prob(i), 0.0f);
      }
    }
    queried += static_cast<int>(r.decoded[t].queried.size());
    const TochField own = target_field.Compute(target_samples.points, target_samples.normals,
                                               HandModel::Default().Pose(r.fit.params[t]).vertices);
    EXPECT_EQ(own.c, r.fitted[t].c) << t;
  }
  EXPECT_GT(queried, 0);
}

/// With the shipped offline model, when it exists: transferring a grasp from a 3 cm cylinder to a
/// 3.3 cm one keeps contact (the fitted hand's contact map overlaps the decoded one on the
/// target: mean C-IoU over the frames with contact > 0) and penetrates the target by at most
/// 2 mm (with the fit's penetration term on, as `toch transfer` runs it).
TEST(OfflineTest, TransferWithTheShippedModelKeepsContactOnAWiderCylinder) {
  const fs::path weights = fs::path(TOCH_SOURCE_DIR) / "models" / "offline" / "weights.pt";
  if (!fs::exists(weights)) GTEST_SKIP() << "no shipped weights at " << weights;
  const RayDevice device;
  const Mesh source = MakeCylinder(0.03f, 0.06f, 64);
  const Mesh target = MakeCylinder(0.033f, 0.06f, 64);
  const std::vector<TrackedFrame> frames = SourceGrasp(device, source, kSeed);
  ASSERT_FALSE(frames.empty());
  OfflineOptions o;
  o.weights = weights;
  o.fit.penetration_weight = 1000.0;  // configs/offline.yaml's transfer.penetration_weight.
  const TransferResult r =
      TransferGrasp(HandModel::Default(), device, source, SampleSurface(source, 2000, kSeed),
                    frames, target, SampleSurface(target, 2000, kSeed), o);
  ASSERT_TRUE(r.fit.usable) << r.fit.message;
  const RayScene scene(device, target);
  int with_contact = 0;
  double ciou = 0.0, penetration_mm = 0.0;
  for (size_t t = 0; t < r.hands.size(); ++t) {
    if (const std::optional<double> iou =
            ContactIouPercent(ContactMap(r.fitted[t]), ContactMap(r.decoded[t].ToField()))) {
      ++with_contact;
      ciou += *iou;
    }
    penetration_mm = std::max(
        penetration_mm,
        ComputePenetrationDepth(HandModel::Default().Pose(r.fit.params[t]).vertices, scene).max_mm);
  }
  ASSERT_GT(with_contact, 0);
  std::cout << "[ transfer ] mean C-IoU " << ciou / with_contact << " % over " << with_contact
            << " frames, max penetration " << penetration_mm << " mm\n";
  EXPECT_GT(ciou / with_contact, 0.0);
  EXPECT_LE(penetration_mm, kMaxTransferPenetrationMm);
}

}  // namespace
}  // namespace toch::filter
