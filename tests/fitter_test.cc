#include "toch/filter/fitter.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <random>

#include "toch/core/field.h"
#include "toch/core/metrics.h"
#include "toch/core/primitives.h"
#include "toch/core/sampling.h"
#include "toch/filter/hand_cost.h"

namespace toch {
namespace {

constexpr uint64_t kSeed = 20220417;  // fixed, so every run sees the same trials
constexpr int kJacobianTrials = 200;
constexpr int kPenetrationJacobianTrials = 50;
constexpr double kFiniteDifferenceStep = 1e-6;  // rad, unit of shape, metres
/// Central differences err by O(h²) plus the rounding of the residual over h; 1e-7 (metres per
/// unit) is 1e-4 of a typical entry.
constexpr double kJacobianTolerance = 1e-7;
/// The penetration's closest point is found in float: a larger step keeps its rounding small.
constexpr double kPenetrationStep = 1e-4;
constexpr double kPenetrationJacobianTolerance = 1e-5;
constexpr double kPoseToleranceM = 1e-6;  // skinning in double against the model's float output
constexpr double kRecoveryMpjpeMm = 1.0;  // a recovered hand within 1 mm of the truth
constexpr int kWarmStartMaxIterations = 4;
constexpr double kResidualPenetrationMm = 1.0;
constexpr double kInitialPenetrationM = 0.008;
constexpr double kReleaseOffsetM = 0.04;
constexpr float kTouchGapM = 0.001;  // between a touching hand's lowest vertex and the surface

/// Fixed, moderately articulated right hand in the object's frame.
HandParams TruePose() {
  HandParams p;
  std::mt19937_64 rng(kSeed);
  std::normal_distribution<double> normal(0.0, 1.0);
  p.pose[0] = 0.3, p.pose[1] = -0.2, p.pose[2] = 0.1;
  for (int i = 3; i < kNumPose; ++i) p.pose[i] = 0.15 * normal(rng);
  for (double& b : p.betas) b = 0.3 * normal(rng);
  p.trans = {0.01, -0.02, 0.015};
  return p;
}

HandParams Perturbed(HandParams p, uint64_t seed, double global_sigma, double finger_sigma,
                     double trans_sigma) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (int i = 0; i < kNumPose; ++i)
    p.pose[i] += (i < 3 ? global_sigma : finger_sigma) * normal(rng);
  for (double& t : p.trans) t += trans_sigma * normal(rng);
  return p;
}

Keypoints KeypointsOf(const HandParams& p) {
  Keypoints k = HandModel::Default().Pose(p).keypoints;
  return k;
}

/// A sphere around the hand with its faces turned inwards: its normals point at the hand from
/// every side, so its exact field covers the whole hand surface that faces outwards.
Mesh EnclosingShell(const Points3f& hand_vertices, float* radius) {
  const Eigen::RowVector3f centre = hand_vertices.colwise().mean();
  *radius = (hand_vertices.rowwise() - centre).rowwise().norm().maxCoeff() + 0.02f;
  Mesh shell = MakeSphere(*radius, 48, 96);
  shell.vertices.rowwise() += centre;
  shell.faces.col(1).swap(shell.faces.col(2));
  return shell;
}

/// The exact field of `hand` against `object`, as a prediction with probabilities 0 or 1.
PredictedField ExactField(const RayDevice& device, const Mesh& object, const HandParams& hand,
                          int num_points, double max_distance) {
  const HandModel& model = HandModel::Default();
  const SurfaceSamples samples = SampleSurface(object, num_points, kSeed);
  FieldOptions options;
  options.max_distance = max_distance;
  FieldComputer computer(device, object, model.data().faces, model.data().v_template, options);
  const TochField field =
      computer.Compute(samples.points, samples.normals, model.Pose(hand).vertices);
  PredictedField predicted;
  predicted.points = samples.points;
  predicted.normals = samples.normals;
  predicted.contact_probability.resize(field.size());
  for (int i = 0; i < field.size(); ++i) predicted.contact_probability(i) = field.c[i];
  predicted.distance = field.d;
  predicted.hand_points = field.y;
  return predicted;
}

/// The default hand with random pose-corrective blend shapes, so that their derivatives are
/// checked too.
HandModel ModelWithCorrectives() {
  HandModelData d = HandModel::Default().data();
  std::mt19937_64 rng(kSeed);
  std::normal_distribution<double> normal(0.0, 1.0);
  d.posedirs = 1e-3 * Eigen::MatrixXd::NullaryExpr(d.shapedirs.rows(), 9 * (kNumJoints - 1),
                                                   [&] { return normal(rng); });
  return HandModel(std::move(d), "default hand with random posedirs");
}

HandBlocks RandomBlocks(std::mt19937_64& rng, double pose_sigma) {
  std::normal_distribution<double> normal(0.0, 1.0);
  HandBlocks b;
  for (double& x : b.global) x = pose_sigma * normal(rng);
  for (double& x : b.articulation) x = pose_sigma * normal(rng);
  for (double& x : b.betas) x = normal(rng);
  for (double& x : b.trans) x = 0.05 * normal(rng);
  return b;
}

/// The largest difference between a cost's analytic Jacobian and central differences of its
/// residuals, over every residual and parameter of the four hand blocks. With `skip_kinks`, a
/// residual that is zero at the point or at either side is skipped: a hinge (the penetration at
/// the surface) has no derivative there.
double MaxJacobianError(const ceres::CostFunction& cost, HandBlocks* blocks,
                        HandEvaluationCallback* callback, double step, bool skip_kinks = false) {
  const int m = cost.num_residuals();
  double* params[4] = {blocks->global.data(), blocks->articulation.data(), blocks->betas.data(),
                       blocks->trans.data()};
  const int sizes[4] = {kGlobalBlockSize, kArticulationBlockSize, kNumBetas, kTransBlockSize};
  std::vector<std::vector<double>> analytic(4);
  double* jacobians[4];
  for (int b = 0; b < 4; ++b) {
    analytic[b].resize(m * sizes[b]);
    jacobians[b] = analytic[b].data();
  }
  std::vector<double> residuals(m), plus(m), minus(m);
  callback->PrepareForEvaluation(true, true);
  EXPECT_TRUE(cost.Evaluate(params, residuals.data(), jacobians));
  double max_error = 0.0;
  for (int b = 0; b < 4; ++b) {
    for (int i = 0; i < sizes[b]; ++i) {
      const double x = params[b][i];
      params[b][i] = x + step;
      callback->PrepareForEvaluation(false, true);
      EXPECT_TRUE(cost.Evaluate(params, plus.data(), nullptr));
      params[b][i] = x - step;
      callback->PrepareForEvaluation(false, true);
      EXPECT_TRUE(cost.Evaluate(params, minus.data(), nullptr));
      params[b][i] = x;
      for (int r = 0; r < m; ++r) {
        if (skip_kinks && (residuals[r] == 0.0 || plus[r] == 0.0 || minus[r] == 0.0)) continue;
        const double numeric = (plus[r] - minus[r]) / (2.0 * step);
        max_error = std::max(max_error, std::abs(numeric - analytic[b][r * sizes[b] + i]));
      }
    }
  }
  callback->PrepareForEvaluation(false, true);
  return max_error;
}

TEST(FitterOptionsTest, DefaultsAreValidAndErrorsNameTheField) {
  EXPECT_TRUE(FitterOptions().Validate().ok());
  FitterOptions options;
  options.contact_threshold = 1.5;
  EXPECT_EQ(options.Validate().message(),
            "FitterOptions::contact_threshold = 1.5. Violated constraint: 0 <= contact_threshold "
            "<= 1");
  options = FitterOptions();
  options.smoothness_weight = -1.0;
  EXPECT_EQ(options.Validate().message(),
            "FitterOptions::smoothness_weight = -1. Violated constraint: finite and >= 0");
  options = FitterOptions();
  options.correspondence_falloff_m = -0.001;
  EXPECT_EQ(
      options.Validate().message(),
      "FitterOptions::correspondence_falloff_m = -0.001. Violated constraint: finite and >= 0");
  options = FitterOptions();
  options.correspondence_gate_m = std::nan("");
  EXPECT_EQ(options.Validate().message(),
            "FitterOptions::correspondence_gate_m = nan. Violated constraint: finite and >= 0");
  options = FitterOptions();
  options.near_surface_scale = -0.01;
  EXPECT_EQ(options.Validate().message(),
            "FitterOptions::near_surface_scale = -0.01. Violated constraint: finite and >= 0");
  options = FitterOptions();
  options.initial_trust_region_radius = 0.0;
  EXPECT_EQ(options.Validate().message(),
            "FitterOptions::initial_trust_region_radius = 0. Violated constraint: finite and > 0");
  options = FitterOptions();
  options.work_budget_rows = 0;
  EXPECT_EQ(options.Validate().message(),
            "FitterOptions::work_budget_rows = 0. Violated constraint: >= 1");
  options = FitterOptions();
  options.time_budget_s = 0.0;
  EXPECT_FALSE(options.Validate().ok());
  RayDevice device;
  EXPECT_THROW(Fitter(HandModel::Default(), device, options), std::invalid_argument);
}

TEST(HandKinematicsTest, MatchesTheModelsVerticesAndKeypoints) {
  const HandModel corrected = ModelWithCorrectives();
  std::mt19937_64 rng(kSeed);
  for (const HandModel* model : {&HandModel::Default(), &corrected}) {
    const SkinningModel skinning(*model);
    std::vector<int> all(model->num_vertices());
    for (int v = 0; v < model->num_vertices(); ++v) all[v] = v;
    HandKinematics kinematics(skinning, all, /*keypoints=*/true);
    for (int trial = 0; trial < 10; ++trial) {
      const HandBlocks blocks = RandomBlocks(rng, 0.4);
      const HandParams params = blocks.ToParams();
      const PosedHand posed = model->Pose(params);
      kinematics.Update(blocks);
      const Vec3d trans(params.trans[0], params.trans[1], params.trans[2]);
      double max_error = 0.0;
      for (int v = 0; v < model->num_vertices(); ++v) {
        const Vec3d p = kinematics.position(kinematics.slot(v)) + trans;
        max_error =
            std::max(max_error, (p - posed.vertices.row(v).cast<double>().transpose()).norm());
      }
      EXPECT_LE(max_error, kPoseToleranceM);
      const Keypoints keypoints = skinning.ComputeKeypoints(params);
      EXPECT_LE((keypoints - posed.keypoints).cwiseAbs().maxCoeff(), kPoseToleranceM);
    }
  }
}

TEST(HandCostTest, CorrespondenceAndAccelerationJacobiansMatchFiniteDifferences) {
  const HandModel corrected = ModelWithCorrectives();
  std::mt19937_64 rng(kSeed);
  std::uniform_int_distribution<int> face_of(0, corrected.data().faces.rows() - 1);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (const HandModel* model : {&HandModel::Default(), &corrected}) {
    const SkinningModel skinning(*model);
    double worst_correspondence = 0.0, worst_acceleration = 0.0;
    for (int trial = 0; trial < kJacobianTrials; ++trial) {
      const int f = face_of(rng);
      const std::array<int, 3> vertices = {model->data().faces(f, 0), model->data().faces(f, 1),
                                           model->data().faces(f, 2)};
      const double u = unit(rng), v = (1.0 - u) * unit(rng);
      HandBlocks blocks = RandomBlocks(rng, 0.5);
      HandKinematics kinematics(skinning, {vertices[0], vertices[1], vertices[2]}, true);
      HandEvaluationCallback callback(&blocks, &kinematics, nullptr);
      const CorrespondenceCost correspondence(&kinematics, vertices, Vec3d(1.0 - u - v, u, v),
                                              Vec3d(0.01, 0.02, -0.03), 20.0);
      worst_correspondence =
          std::max(worst_correspondence,
                   MaxJacobianError(correspondence, &blocks, &callback, kFiniteDifferenceStep));
      const Keypoints previous = skinning.ComputeKeypoints(RandomBlocks(rng, 0.3).ToParams());
      const Keypoints before = skinning.ComputeKeypoints(RandomBlocks(rng, 0.3).ToParams());
      KeypointWeights weights = UniformKeypointWeights(1.0);
      weights[kNumKeypoints - 1] = 0.25;  // per-keypoint weights
      const KeypointTargetCost acceleration(&kinematics, AccelerationTargets(previous, before),
                                            weights);
      worst_acceleration =
          std::max(worst_acceleration,
                   MaxJacobianError(acceleration, &blocks, &callback, kFiniteDifferenceStep));
    }
    EXPECT_LE(worst_correspondence, kJacobianTolerance);
    EXPECT_LE(worst_acceleration, kJacobianTolerance);
  }
}

/// A box whose top face lies `depth` above the lowest vertex of the rest hand: the hand's lowest
/// part is pushed into it. Its sides are far from the hand, so the top face is every penetrating
/// vertex's closest face.
Mesh BoxUnderTheHand(const Points3f& vertices, float depth) {
  const Eigen::RowVector3f lo = vertices.colwise().minCoeff(), hi = vertices.colwise().maxCoeff();
  const Eigen::RowVector3f half(0.5f * (hi.x() - lo.x()) + 0.1f, 0.5f * (hi.y() - lo.y()) + 0.1f,
                                0.05f);
  Mesh box = MakeBox(half.transpose());
  const Eigen::RowVector3f centre(0.5f * (lo.x() + hi.x()), 0.5f * (lo.y() + hi.y()),
                                  lo.z() + depth - half.z());
  box.vertices.rowwise() += centre;
  return box;
}

TEST(HandCostTest, PenetrationJacobianMatchesFiniteDifferences) {
  const HandModel& model = HandModel::Default();
  const SkinningModel skinning(model);
  RayDevice device;
  const RayScene box(device, BoxUnderTheHand(model.data().v_template, kInitialPenetrationM));
  std::vector<int> all(model.num_vertices());
  for (int v = 0; v < model.num_vertices(); ++v) all[v] = v;
  std::mt19937_64 rng(kSeed);
  std::normal_distribution<double> normal(0.0, 1.0);
  double worst = 0.0;
  int penetrating = 0;
  for (int trial = 0; trial < kPenetrationJacobianTrials; ++trial) {
    HandBlocks blocks;
    for (double& x : blocks.global) x = 0.05 * normal(rng);
    for (double& x : blocks.articulation) x = 0.1 * normal(rng);
    for (double& x : blocks.betas) x = 0.5 * normal(rng);
    for (double& x : blocks.trans) x = 0.001 * normal(rng);
    HandKinematics kinematics(skinning, all, false);
    std::vector<int> slots;
    for (int v : all) slots.push_back(kinematics.slot(v));
    PenetrationTracker tracker(box, slots, 0.01f);
    HandEvaluationCallback callback(&blocks, &kinematics, &tracker);
    const PenetrationCost cost(&kinematics, &tracker, 100.0);
    worst = std::max(worst, MaxJacobianError(cost, &blocks, &callback, kPenetrationStep, true));
    penetrating += tracker.num_penetrating();
  }
  EXPECT_GT(penetrating, kPenetrationJacobianTrials);  // the trials do exercise the term
  EXPECT_LE(worst, kPenetrationJacobianTolerance);
}

TEST(HandCostTest, PenetrationCandidatesAreTheVerticesInsideOrNearTheObject) {
  const HandModel& model = HandModel::Default();
  RayDevice device;
  const Points3f vertices = model.data().v_template;
  const RayScene box(device, BoxUnderTheHand(vertices, kInitialPenetrationM));
  constexpr double kMargin = 0.01;
  std::vector<int> every_vertex_queried;
  for (int v = 0; v < vertices.rows(); ++v) {
    const Vec3f p = vertices.row(v).transpose();
    if (box.Closest(p, static_cast<float>(kMargin)) || box.Contains(p)) {
      every_vertex_queried.push_back(v);
    }
  }
  const std::vector<int> candidates = PenetrationCandidates(vertices, box, kMargin);
  EXPECT_FALSE(candidates.empty());
  EXPECT_LT(candidates.size(), static_cast<size_t>(vertices.rows()));
  EXPECT_EQ(candidates, every_vertex_queried);
}

TEST(HandCostTest, NearSurfaceRowsResistMotionAlongTheNormalWithoutAResidual) {
  const HandModel& model = HandModel::Default();
  const SkinningModel skinning(model);
  RayDevice device;
  // The box's top face 1 mm below the rest hand's lowest vertex: the lowest vertices are just
  // outside, the rest farther than the near-surface distance.
  constexpr float kGapM = 0.001f;
  constexpr float kNearM = 0.002f;
  constexpr double kScale = 0.04;
  constexpr double kWeight = 100.0;
  const RayScene box(device, BoxUnderTheHand(model.data().v_template, -kGapM));
  std::vector<int> all(model.num_vertices());
  for (int v = 0; v < model.num_vertices(); ++v) all[v] = v;
  HandBlocks blocks;
  HandKinematics kinematics(skinning, all, false);
  std::vector<int> slots;
  for (int v : all) slots.push_back(kinematics.slot(v));
  PenetrationTracker tracker(box, slots, 0.01f, NearSurfaceOptions{kNearM, kScale});
  HandEvaluationCallback callback(&blocks, &kinematics, &tracker);
  const PenetrationCost cost(&kinematics, &tracker, kWeight);

  // A cost-only evaluation has no rows outside; a Jacobian evaluation at the same point has.
  callback.PrepareForEvaluation(false, true);
  for (int i = 0; i < tracker.size(); ++i) ASSERT_TRUE(tracker.gradient(i).isZero(0.0)) << i;
  callback.PrepareForEvaluation(true, false);
  const double lowest = model.data().v_template.col(2).minCoeff();
  const Vec3d row(0.0, 0.0, -std::sqrt(kScale));  // −√scale times the top face's normal
  int near = 0;
  for (int i = 0; i < tracker.size(); ++i) {
    EXPECT_EQ(tracker.depth(i), 0.0);
    const double height = model.data().v_template(all[i], 2) - lowest + kGapM;
    if (height < kNearM - 1e-5) {
      EXPECT_TRUE(tracker.gradient(i).isApprox(row, 1e-6)) << i;
      ++near;
    } else if (height > kNearM + 1e-5) {
      EXPECT_TRUE(tracker.gradient(i).isZero(0.0)) << i;
    }
  }
  EXPECT_GT(near, 0);
  EXPECT_EQ(tracker.num_penetrating(), 0);

  // The residuals stay zero; a near row's Jacobian in the translation is √w times its row.
  std::vector<double> residuals(cost.num_residuals());
  std::vector<std::vector<double>> jacobians = {
      std::vector<double>(cost.num_residuals() * kGlobalBlockSize),
      std::vector<double>(cost.num_residuals() * kArticulationBlockSize),
      std::vector<double>(cost.num_residuals() * kNumBetas),
      std::vector<double>(cost.num_residuals() * kTransBlockSize)};
  double* jacobian_blocks[4] = {jacobians[0].data(), jacobians[1].data(), jacobians[2].data(),
                                jacobians[3].data()};
  double* params[4] = {blocks.global.data(), blocks.articulation.data(), blocks.betas.data(),
                       blocks.trans.data()};
  ASSERT_TRUE(cost.Evaluate(params, residuals.data(), jacobian_blocks));
  for (int i = 0; i < tracker.size(); ++i) {
    EXPECT_EQ(residuals[i], 0.0);
    const Eigen::Map<const Eigen::RowVector3d> trans_row(&jacobians[3][3 * i]);
    EXPECT_TRUE(trans_row.transpose().isApprox(std::sqrt(kWeight) * tracker.gradient(i), 1e-12) ||
                (trans_row.isZero(0.0) && tracker.gradient(i).isZero(0.0)))
        << i;
  }
}

class FitterTest : public ::testing::Test {
 protected:
  FitterOptions Options() const {
    FitterOptions options;
    // Correctness here; speed is bench/fitter_benchmark.cc's. The shell fields have many more
    // correspondences than a live frame, whose budget would end these fits early.
    options.time_budget_s = 2.0;
    options.work_budget_rows = std::int64_t{1} << 40;
    options.full_max_iterations = 100;
    return options;
  }

  /// The exact field of `hand` on its enclosing shell, at `num_points` samples.
  PredictedField ShellField(const HandParams& hand, int num_points) const {
    float radius = 0.0f;
    const Mesh shell = EnclosingShell(HandModel::Default().Pose(hand).vertices, &radius);
    return ExactField(device_, shell, hand, num_points, 2.0 * radius);
  }

  RayDevice device_;
};

TEST_F(FitterTest, RecoversAKnownPoseFromItsExactField) {
  const HandModel& model = HandModel::Default();
  const HandParams truth = TruePose();
  const PredictedField field = ShellField(truth, 3000);
  const HandParams observed = Perturbed(truth, kSeed + 1, 0.05, 0.1, 0.005);
  FitterOptions options = Options();
  options.max_correspondences = field.size();  // the whole field: recovery, not speed
  options.correspondence_gate_m = 0.0;         // a start farther off than any tracker's error
  // An exact field earns the authors' trust in the correspondences against the prior (the
  // defaults hold the fingers against a denoised field's errors).
  options.correspondence_weight = 20.0;
  options.prior_pose_weight = 0.01;
  const Fitter fitter(model, device_, options);
  const FitResult result = fitter.Fit(field, observed);
  ASSERT_EQ(result.status, FitStatus::kConverged) << result.message;
  EXPECT_GT(result.num_correspondences, 1000);
  EXPECT_GT(MpjpeMm(KeypointsOf(observed), KeypointsOf(truth)), 5.0);
  EXPECT_LT(MpjpeMm(KeypointsOf(result.params), KeypointsOf(truth)), kRecoveryMpjpeMm);
  EXPECT_LT(result.final_cost, result.initial_cost);
}

TEST_F(FitterTest, CorrespondencesWeighByTheirDistanceFalloff) {
  const HandModel& model = HandModel::Default();
  const HandParams truth = TruePose();
  const PredictedField field = ShellField(truth, 500);
  const RayScene template_scene(device_, model.Template(Side::kRight));
  std::vector<float> distances;
  for (int i = 0; i < field.size(); ++i) {
    if (field.contact_probability(i) >= 0.5) distances.push_back(field.distance(i));
  }
  ASSERT_GT(distances.size(), 50u);
  constexpr double kFalloffM = 0.01;
  double weight = 1.0;
  const std::vector<Correspondence> weighed = SelectCorrespondences(
      field, 0.5, field.size(), template_scene, model.data().faces, &weight, kFalloffM);
  ASSERT_EQ(weighed.size(), distances.size());
  EXPECT_EQ(weight, 1.0);  // nothing thinned
  double lightest = 1.0, heaviest = 0.0;
  for (size_t k = 0; k < weighed.size(); ++k) {
    EXPECT_NEAR(weighed[k].weight, 1.0 / (1.0 + std::abs(distances[k]) / kFalloffM), 1e-12) << k;
    lightest = std::min(lightest, weighed[k].weight);
    heaviest = std::max(heaviest, weighed[k].weight);
  }
  EXPECT_LT(lightest, 0.5 * heaviest);  // the shell's distances vary: the falloff does weigh
  for (const Correspondence& c : SelectCorrespondences(field, 0.5, field.size(), template_scene,
                                                       model.data().faces, &weight, 0.0)) {
    EXPECT_EQ(c.weight, 1.0);
  }
}

TEST_F(FitterTest, WarmStartedSecondFrameConvergesInAFewIterations) {
  const HandModel& model = HandModel::Default();
  const HandParams truth = TruePose();
  const PredictedField field = ShellField(truth, 1000);
  const HandParams observed = Perturbed(truth, kSeed + 2, 0.05, 0.1, 0.005);
  const Fitter fitter(model, device_, Options());
  const FitResult first = fitter.Fit(field, observed);
  ASSERT_EQ(first.status, FitStatus::kConverged) << first.message;
  FitHistory history;
  history.previous = first.params;
  const FitResult second = fitter.Fit(field, observed, history);
  EXPECT_EQ(second.status, FitStatus::kConverged) << second.message;
  EXPECT_LE(second.iterations, kWarmStartMaxIterations);
  EXPECT_LT(second.iterations, first.iterations);
  history.before_previous = first.params;
  history.previous = second.params;
  const FitResult third = fitter.Fit(field, observed, history);
  EXPECT_EQ(third.status, FitStatus::kConverged) << third.message;
  EXPECT_LE(third.iterations, kWarmStartMaxIterations);
}

TEST_F(FitterTest, AbsurdTargetsAreReportedAsDiverged) {
  const HandModel& model = HandModel::Default();
  const HandParams truth = TruePose();
  PredictedField field = ShellField(truth, 1000);
  field.distance.array() += 1.0f;  // every target a metre beyond the hand
  FitterOptions options = Options();
  options.correspondence_gate_m = 0.0;  // the gate would drop them all: this is the check behind it
  const Fitter fitter(model, device_, options);
  const FitResult result = fitter.Fit(field, truth);
  EXPECT_EQ(result.status, FitStatus::kDiverged) << result.message;
  EXPECT_FALSE(result.usable());
  EXPECT_GT(result.deviation_m, fitter.options().max_deviation_m);
}

TEST_F(FitterTest, TheGateDropsTargetsFarFromTheTrackersHand) {
  // A field that still holds the hand where it was, while the tracker's hand has moved 4 cm away
  // (a grasp being released): ungated, the fit follows the field; gated at 2 cm, it keeps the
  // tracker's hand.
  const HandModel& model = HandModel::Default();
  const HandParams held = TruePose();
  const PredictedField field = ShellField(held, 1000);
  HandParams observed = held;
  observed.trans[2] += kReleaseOffsetM;
  const Points3f observed_vertices = model.Pose(observed).vertices;

  const RayScene template_scene(device_, model.Template(Side::kRight));
  double weight = 1.0;
  const std::vector<Correspondence> all =
      SelectCorrespondences(field, 0.5, field.size(), template_scene, model.data().faces, &weight);
  ASSERT_GT(all.size(), 100u);
  EXPECT_TRUE(GateByObservation(all, observed_vertices, 0.5 * kReleaseOffsetM).empty());
  EXPECT_EQ(GateByObservation(all, model.Pose(held).vertices, 0.5 * kReleaseOffsetM).size(),
            all.size());

  FitterOptions options = Options();
  options.correspondence_gate_m = 0.0;
  const FitResult ungated = Fitter(model, device_, options).Fit(field, observed);
  ASSERT_TRUE(ungated.usable()) << ungated.message;
  EXPECT_LT(MpjpeMm(KeypointsOf(ungated.params), KeypointsOf(held)), 5.0);

  options.correspondence_gate_m = 0.5 * kReleaseOffsetM;
  const FitResult gated = Fitter(model, device_, options).Fit(field, observed);
  ASSERT_EQ(gated.status, FitStatus::kConverged) << gated.message;
  EXPECT_EQ(gated.num_correspondences, 0);
  EXPECT_LT(MpjpeMm(KeypointsOf(gated.params), KeypointsOf(observed)), 1.0);

  // A frame's own gate replaces the options' gate: tighter, wider, or none (0).
  const Fitter tight(model, device_, options);
  options.correspondence_gate_m = 0.0;
  const Fitter open(model, device_, options);
  EXPECT_EQ(open.Fit(field, observed, {}, nullptr, 0.5 * kReleaseOffsetM).num_correspondences, 0);
  const FitResult reopened = tight.Fit(field, observed, {}, nullptr, 0.0);
  EXPECT_EQ(reopened.num_correspondences, ungated.num_correspondences);
  EXPECT_EQ(reopened.params.pose, ungated.params.pose);
  EXPECT_THROW(open.Fit(field, observed, {}, nullptr, -1.0), std::invalid_argument);
  EXPECT_THROW(open.Fit(field, observed, {}, nullptr, std::nan("")), std::invalid_argument);
}

TEST_F(FitterTest, AnExhaustedCpuTimeGuardIsReportedAndKeepsTheWarmStart) {
  const HandModel& model = HandModel::Default();
  const HandParams truth = TruePose();
  const PredictedField field = ShellField(truth, 1000);
  const HandParams observed = Perturbed(truth, kSeed + 3, 0.05, 0.1, 0.005);
  FitterOptions options = Options();
  options.time_budget_s = 1e-9;
  const Fitter fitter(model, device_, options);
  const FitResult result = fitter.Fit(field, observed);
  EXPECT_EQ(result.status, FitStatus::kBudgetExhausted);
  EXPECT_FALSE(result.usable());
  EXPECT_TRUE(result.cpu_time_ran_out);
  EXPECT_EQ(result.params.pose, observed.pose);
  EXPECT_EQ(result.params.trans, observed.trans);
  EXPECT_NE(result.message.find("CPU-time guard"), std::string::npos) << result.message;
}

TEST_F(FitterTest, TheWorkBudgetEndsTheFitAtTheSamePointEveryTime) {
  const HandParams truth = TruePose();
  const PredictedField field = ShellField(truth, 1000);
  const HandParams observed = Perturbed(truth, kSeed + 3, 0.05, 0.1, 0.005);
  FitterOptions options = Options();
  options.time_budget_s = 60.0;
  const FitResult full = Fitter(HandModel::Default(), device_, options).Fit(field, observed);
  ASSERT_EQ(full.status, FitStatus::kConverged) << full.message;
  ASSERT_GT(full.iterations, 4);

  // Just enough for the whole fit: the same fit, converged.
  options.work_budget_rows = full.work_rows + 1;
  const FitResult enough = Fitter(HandModel::Default(), device_, options).Fit(field, observed);
  EXPECT_EQ(enough.status, FitStatus::kConverged);
  EXPECT_EQ(enough.params.pose, full.params.pose);
  EXPECT_EQ(enough.work_rows, full.work_rows);

  // Half of it: ended early, at the same point on every run, which is still an improvement on
  // the warm start that passed the converged fit's checks.
  options.work_budget_rows = full.work_rows / 2;
  const Fitter half(HandModel::Default(), device_, options);
  const FitResult first = half.Fit(field, observed);
  const FitResult second = half.Fit(field, observed);
  ASSERT_EQ(first.status, FitStatus::kBudgetExhausted) << first.message;
  EXPECT_NE(first.message.find("work budget"), std::string::npos) << first.message;
  EXPECT_FALSE(first.cpu_time_ran_out);
  EXPECT_FALSE(first.usable());
  EXPECT_GE(first.work_rows, options.work_budget_rows);
  EXPECT_LT(first.iterations, full.iterations);
  EXPECT_LT(first.final_cost, first.initial_cost);
  EXPECT_GT(first.final_cost, full.final_cost);
  EXPECT_EQ(second.status, FitStatus::kBudgetExhausted);
  EXPECT_EQ(first.params.pose, second.params.pose);
  EXPECT_EQ(first.params.trans, second.params.trans);
  EXPECT_EQ(first.iterations, second.iterations);
  EXPECT_EQ(first.work_rows, second.work_rows);
}

TEST_F(FitterTest, TheBudgetCountsTheFitsOwnThreadCpuTime) {
  const HandParams truth = TruePose();
  const FitResult result =
      Fitter(HandModel::Default(), device_, Options())
          .Fit(ShellField(truth, 1000), Perturbed(truth, kSeed + 3, 0.05, 0.1, 0.005));
  EXPECT_GT(result.cpu_time_ns, 0);
  // One thread's CPU time within the call cannot exceed the call's wall-clock time.
  EXPECT_LE(result.cpu_time_ns, result.time_ns);
}

TEST_F(FitterTest, TheIterationCapEndsTheFitTheSameWayEveryTime) {
  const HandParams truth = TruePose();
  const PredictedField field = ShellField(truth, 1000);
  const HandParams observed = Perturbed(truth, kSeed + 3, 0.05, 0.1, 0.005);
  FitterOptions options = Options();
  options.full_max_iterations = 1;
  options.time_budget_s = 60.0;
  const Fitter fitter(HandModel::Default(), device_, options);
  const FitResult first = fitter.Fit(field, observed);
  const FitResult second = fitter.Fit(field, observed);
  ASSERT_EQ(first.status, FitStatus::kBudgetExhausted) << first.message;
  EXPECT_NE(first.message.find("iteration cap"), std::string::npos) << first.message;
  EXPECT_EQ(second.status, FitStatus::kBudgetExhausted);
  EXPECT_EQ(first.params.pose, second.params.pose);
  EXPECT_EQ(first.params.trans, second.params.trans);
  EXPECT_EQ(first.iterations, second.iterations);
}

TEST_F(FitterTest, PenetrationTermPushesTheHandOutOfABox) {
  const HandModel& model = HandModel::Default();
  const HandParams rest;
  const RayScene box(device_, BoxUnderTheHand(model.data().v_template, kInitialPenetrationM));
  const PenetrationDepth before = ComputePenetrationDepth(model.Pose(rest).vertices, box);
  ASSERT_GT(before.max_mm, 0.9e3 * kInitialPenetrationM);
  const PredictedField no_contact;  // nothing but the prior and the penetration

  FitterOptions options = Options();
  options.penetration_weight = 0.0;
  const FitResult ignored = Fitter(model, device_, options).Fit(no_contact, rest, {}, &box);
  EXPECT_NEAR(ComputePenetrationDepth(model.Pose(ignored.params).vertices, box).max_mm,
              before.max_mm, 1e-3);

  const Fitter fitter(model, device_, Options());
  const FitResult result = fitter.Fit(no_contact, rest, {}, &box);
  ASSERT_EQ(result.status, FitStatus::kConverged) << result.message;
  const PenetrationDepth after = ComputePenetrationDepth(model.Pose(result.params).vertices, box);
  EXPECT_LT(after.max_mm, kResidualPenetrationMm);
  EXPECT_LT(after.num_penetrating, before.num_penetrating);
}

TEST_F(FitterTest, NearSurfaceRowsLeaveTheMinimumWhereItWas) {
  // A hand sunk into a sphere that its exact field says it touches (1 mm above): the fit pushes it
  // out through the near-surface band, with and without the rows; both must end at one minimum.
  const HandModel& model = HandModel::Default();
  for (const float radius : {0.05f, 0.08f}) {
    for (const double sink : {0.004, 0.008}) {
      for (const double curl : {0.0, 0.3}) {
        HandParams truth;
        for (int j = 1; j < kNumJoints; ++j) truth.pose[3 * j + 2] = curl;
        const Points3f posed = model.Pose(truth).vertices;
        int low = 0;
        posed.col(2).minCoeff(&low);
        Mesh sphere = MakeSphere(radius, 64, 128);
        sphere.vertices.rowwise() +=
            posed.row(low) - Eigen::RowVector3f(0.0f, 0.0f, kTouchGapM + radius);
        const RayScene scene(device_, sphere);
        const PredictedField field = ExactField(device_, sphere, truth, 1000, 0.05);
        HandParams observed = truth;
        observed.trans[2] -= sink;
        ASSERT_GT(ComputePenetrationDepth(model.Pose(observed).vertices, scene).num_penetrating, 0);
        FitHistory history;
        history.previous = observed;
        FitterOptions options = Options();
        // Both run to the minimum, to compare where they end.
        options.function_tolerance = 1e-8;
        options.full_max_iterations = 400;
        options.near_surface_m = 0.0;
        const FitResult plain =
            Fitter(model, device_, options).Fit(field, observed, history, &scene);
        options.near_surface_m = 0.002;
        options.near_surface_scale = 0.01;
        const FitResult near =
            Fitter(model, device_, options).Fit(field, observed, history, &scene);
        ASSERT_EQ(plain.status, FitStatus::kConverged) << plain.message;
        ASSERT_EQ(near.status, FitStatus::kConverged) << near.message;
        EXPECT_NEAR(near.final_cost, plain.final_cost, 1e-3 * plain.final_cost)
            << radius << " " << sink << " " << curl;
        EXPECT_LT(MpjpeMm(KeypointsOf(near.params), KeypointsOf(plain.params)), 0.1)
            << radius << " " << sink << " " << curl;
      }
    }
  }
}

TEST_F(FitterTest, WithoutAFieldTheQuadraticTermsGiveTheirWeightedMean) {
  // With no correspondence the energy is quadratic in each block, so its minimiser is the
  // weighted mean of the targets, and the reported cost must be the energy itself there.
  const HandModel& model = HandModel::Default();
  const HandParams observed = Perturbed(TruePose(), kSeed + 4, 0.1, 0.2, 0.01);
  FitHistory history;
  history.previous = Perturbed(TruePose(), kSeed + 5, 0.1, 0.2, 0.01);
  FitterOptions options = Options();
  options.optimize_shape = true;  // the shape's minimiser too
  const FitResult result = Fitter(model, device_, options).Fit(PredictedField(), observed, history);
  ASSERT_EQ(result.status, FitStatus::kConverged) << result.message;
  const double wp = options.prior_pose_weight, ws = options.smoothness_weight;
  const double wn = options.pose_norm_weight;
  double energy = 0.0;
  for (int i = 0; i < kNumPose; ++i) {
    const double norm = i < 3 ? 0.0 : wn;
    const double expected =
        (wp * observed.pose[i] + ws * history.previous->pose[i]) / (wp + ws + norm);
    EXPECT_NEAR(result.params.pose[i], expected, kPoseToleranceM) << i;
    const double x = result.params.pose[i];
    energy += wp * std::pow(x - observed.pose[i], 2) +
              ws * std::pow(x - history.previous->pose[i], 2) + norm * x * x;
  }
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(result.params.trans[i], observed.trans[i], kPoseToleranceM);
    energy += options.prior_trans_weight * std::pow(result.params.trans[i] - observed.trans[i], 2);
  }
  // The shape: pulled toward zero (w_β) and toward the tracker's (the prior).
  const double wb = options.shape_weight, wo = options.prior_shape_weight;
  for (int i = 0; i < kNumBetas; ++i) {
    const double b = result.params.betas[i], o = observed.betas[i];
    EXPECT_NEAR(b, wo * o / (wb + wo), kPoseToleranceM) << i;
    energy += wb * b * b + wo * (b - o) * (b - o);
  }
  EXPECT_NEAR(result.final_cost, energy, 1e-9 * energy);
}

TEST_F(FitterTest, RejectsALeftHand) {
  const Fitter fitter(HandModel::Default(), device_);
  HandParams left;
  left.side = Side::kLeft;
  EXPECT_THROW(fitter.Fit(PredictedField(), left), std::invalid_argument);
}

}  // namespace
}  // namespace toch
