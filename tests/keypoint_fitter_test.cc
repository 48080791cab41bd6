#include "toch/filter/keypoint_fitter.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "toch/core/hand_joints.h"
#include "toch/core/hand_observation.h"
#include "toch/core/keypoint_order.h"
#include "toch/core/metrics.h"

namespace toch {
namespace {

constexpr int kNumPoses = 12;
constexpr int kNumFrames = 40;
constexpr double kExactMpjpeMm = 2.0;
constexpr double kNoiseSigmaM = 0.005;
constexpr std::uint64_t kSeed = 11;
/// How far a hidden finger's base may be from the truth's, metres (it moves with the palm), and
/// its tip from where the same hand's finger at rest would put it (the prior holds it there).
constexpr double kHiddenBaseToleranceM = 0.005;
constexpr double kHiddenTipToleranceM = 0.01;

const HandModel& Model() { return HandModel::Default(); }

Keypoints KeypointsOf(const HandParams& params) { return Model().Pose(params).keypoints; }

/// The flexion and abduction of each digit's joints in a pose, radians (hand_joints.h).
double Flexion(const JointAxes& axes, const HandParams& p, int digit, int segment) {
  return Eigen::Map<const Vec3d>(p.pose.data() + 3 * JointOf(digit, segment))
      .dot(axes.flexion(digit, segment));
}

/// A hand pose a tracker could report: a random orientation, each joint bent within its
/// anatomical range (the outer 10% left out) about its own axes, a random shape and position.
HandParams RandomHand(std::mt19937_64& rng) {
  static const JointAxes axes(Model());
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> unit(0.05, 0.95);
  HandParams p;
  for (int i = 0; i < 3; ++i) p.pose[i] = 1.2 * normal(rng);
  for (int d = 0; d < kNumDigits; ++d) {
    for (int k = 0; k < 3; ++k) {
      const JointRange flexion = FlexionRange(d, k);
      Vec3d theta = (flexion.min + unit(rng) * (flexion.max - flexion.min)) * axes.flexion(d, k);
      if (k == 0) {
        const JointRange abduction = AbductionRange(d);
        theta += (abduction.min + unit(rng) * (abduction.max - abduction.min)) * axes.abduction(d);
      }
      Eigen::Map<Vec3d>(p.pose.data() + 3 * JointOf(d, k)) = theta;
    }
  }
  for (double& b : p.betas) b = 0.7 * normal(rng);
  for (int i = 0; i < 3; ++i) p.trans[i] = 0.3 * normal(rng);
  return p;
}

/// A smooth motion through `from` and `to`: the pose blended linearly over the sequence.
HandParams Blend(const HandParams& from, const HandParams& to, double s) {
  HandParams p = from;
  for (int i = 0; i < kNumPose; ++i) p.pose[i] = (1 - s) * from.pose[i] + s * to.pose[i];
  for (int i = 0; i < 3; ++i) p.trans[i] = (1 - s) * from.trans[i] + s * to.trans[i];
  return p;
}

TEST(KeypointFitterTest, RecoversKnownPosesFromTheirExactKeypoints) {
  std::mt19937_64 rng(kSeed);
  for (int trial = 0; trial < kNumPoses; ++trial) {
    const HandParams truth = RandomHand(rng);
    KeypointFitter fitter(Model());
    KeypointObservation observation;
    observation.positions = KeypointsOf(truth);
    const KeypointFitResult fit = fitter.Fit(observation);
    EXPECT_LT(MpjpeMm(KeypointsOf(fit.params), observation.positions), kExactMpjpeMm)
        << "pose " << trial;
    EXPECT_LT(fit.rms_m, 1e-3 * kExactMpjpeMm) << "pose " << trial;
  }
}

TEST(KeypointFitterTest, AStreamOfNoisyKeypointsComesBackCloserToTheTruth) {
  std::mt19937_64 rng(kSeed + 1);
  std::normal_distribution<double> noise(0.0, kNoiseSigmaM);
  const HandParams from = RandomHand(rng), to = RandomHand(rng);
  KeypointFitter fitter(Model());
  double input_mm = 0.0, fitted_mm = 0.0;
  for (int t = 0; t < kNumFrames; ++t) {
    const Keypoints truth = KeypointsOf(Blend(from, to, t / (kNumFrames - 1.0)));
    KeypointObservation observation;
    observation.positions = truth;
    for (int k = 0; k < kNumKeypoints; ++k) {
      for (int c = 0; c < 3; ++c) observation.positions(k, c) += noise(rng);
    }
    const KeypointFitResult fit = fitter.Fit(observation);
    input_mm += MpjpeMm(observation.positions, truth) / kNumFrames;
    fitted_mm += MpjpeMm(KeypointsOf(fit.params), truth) / kNumFrames;
  }
  EXPECT_LT(fitted_mm, input_mm);
}

TEST(KeypointFitterTest, AFingerWithoutKeypointsStaysPlausible) {
  // The index finger (joints 1-3 and its tip, keypoint 17) is not observed.
  constexpr std::array<int, 4> kIndex = {1, 2, 3, 17};
  std::mt19937_64 rng(kSeed + 2);
  KeypointFitter fitter(Model());
  for (int trial = 0; trial < kNumPoses; ++trial) {
    const HandParams truth = RandomHand(rng);
    KeypointObservation observation;
    observation.positions = KeypointsOf(truth);
    for (int k : kIndex) {
      observation.confidence[k] = 0.0;
      observation.positions.row(k).setConstant(std::nan(""));  // never read
    }
    fitter.Reset();
    const KeypointFitResult fit = fitter.Fit(observation);
    const Keypoints fitted = KeypointsOf(fit.params);
    for (int i = 3; i < kNumPose; ++i) {
      ASSERT_TRUE(std::isfinite(fit.params.pose[i]));
      EXPECT_LE(std::abs(fit.params.pose[i]), fitter.options().articulation_bound_rad);
    }
    // The observed keypoints are still met. The hidden finger keeps to the hand: its base moves
    // with the palm, and the prior holds the finger near rest.
    EXPECT_LT(fit.rms_m, 1e-3 * kExactMpjpeMm) << "pose " << trial;
    const Keypoints truth_keypoints = KeypointsOf(truth);
    EXPECT_LT((fitted.row(1) - truth_keypoints.row(1)).norm(), kHiddenBaseToleranceM)
        << "pose " << trial;
    HandParams finger_at_rest = fit.params;
    for (int i = 3; i < 12; ++i) finger_at_rest.pose[i] = 0.0;  // index joints 1-3
    EXPECT_LT((fitted.row(17) - KeypointsOf(finger_at_rest).row(17)).norm(), kHiddenTipToleranceM)
        << "pose " << trial;
  }
}

TEST(KeypointFitterTest, MissingAndWildKeypointsGiveFingersWithinTheAnatomicalLimits) {
  // Half the keypoints unseen (confidence 0), and the seen fingertips thrown 3 cm off: the
  // fingers stay within their limits (up to the stiff wall's give) and turn about their own axes.
  constexpr double kWallGiveRad = 0.05;
  // A finger's passive axial rotation is about 10°.
  constexpr double kTwistRad = 0.2;
  const JointAxes axes(Model());
  std::mt19937_64 rng(kSeed + 5);
  std::normal_distribution<double> wild(0.0, 0.03);
  KeypointFitter fitter(Model());
  for (int trial = 0; trial < kNumPoses; ++trial) {
    const HandParams truth = RandomHand(rng);
    KeypointObservation observation;
    observation.positions = KeypointsOf(truth);
    for (int k = 0; k < kNumKeypoints; ++k) {
      const bool palm =
          std::find(kPalmKeypoints.begin(), kPalmKeypoints.end(), k) != kPalmKeypoints.end();
      if (!palm && rng() % 2 == 0) observation.confidence[k] = 0.0;
      if (k >= kNumJoints) {
        for (int c = 0; c < 3; ++c) observation.positions(k, c) += wild(rng);
      }
    }
    fitter.Reset();
    const HandParams fit = fitter.Fit(observation).params;
    for (int d = 0; d < kNumDigits; ++d) {
      for (int k = 0; k < 3; ++k) {
        SCOPED_TRACE("pose " + std::to_string(trial) + ", digit " + std::to_string(d) + ", joint " +
                     std::to_string(k));
        const JointRange range = FlexionRange(d, k);
        const double flexion = Flexion(axes, fit, d, k);
        EXPECT_GE(flexion, range.min - kWallGiveRad);
        EXPECT_LE(flexion, range.max + kWallGiveRad);
        const Eigen::Map<const Vec3d> theta(fit.pose.data() + 3 * JointOf(d, k));
        const Vec3d f = axes.flexion(d, k);
        const Vec3d b = (axes.abduction(d) - axes.abduction(d).dot(f) * f).normalized();
        EXPECT_LT(std::abs(theta.dot(f.cross(b))), kTwistRad);
        const double abduction = theta.dot(b);
        const JointRange abduction_range = k == 0 ? AbductionRange(d) : JointRange{0.0, 0.0};
        EXPECT_GE(abduction, abduction_range.min - kWallGiveRad);
        EXPECT_LE(abduction, abduction_range.max + kWallGiveRad);
      }
    }
  }
}

TEST(KeypointFitterTest, MediapipeOrderedKeypointsGiveTheSameFit) {
  std::mt19937_64 rng(kSeed + 6);
  const HandParams truth = RandomHand(rng);
  KeypointObservation observation;
  observation.positions = KeypointsOf(truth);
  for (int k = 0; k < kNumKeypoints; ++k) observation.confidence[k] = 0.5 + 0.025 * k;
  // As a MediaPipe tracker lists them, and back: the fit sees the same observation.
  const Keypoints listed = FromManoOrder(observation.positions, KeypointOrder::kMediapipe);
  KeypointValues listed_confidence;
  for (int i = 0; i < kNumKeypoints; ++i) {
    listed_confidence[i] = observation.confidence[kManoOfMediapipe[i]];
  }
  EXPECT_NE(listed, observation.positions);
  KeypointObservation round_trip = observation;
  round_trip.positions = ToManoOrder(listed, KeypointOrder::kMediapipe);
  round_trip.confidence = ToManoOrder(listed_confidence, KeypointOrder::kMediapipe);
  EXPECT_EQ(round_trip.positions, observation.positions);
  EXPECT_EQ(round_trip.confidence, observation.confidence);
  KeypointFitter a(Model()), b(Model());
  const HandParams fit_a = a.Fit(observation).params;
  const HandParams fit_b = b.Fit(round_trip).params;
  EXPECT_EQ(fit_a.pose, fit_b.pose);
  EXPECT_LT(MpjpeMm(KeypointsOf(fit_b), observation.positions), kExactMpjpeMm);
  // MediaPipe's wrist, thumb tip and pinky tip are MANO's 0, 16 and 20.
  EXPECT_EQ(listed.row(0), observation.positions.row(0));
  EXPECT_EQ(listed.row(4), observation.positions.row(16));
  EXPECT_EQ(listed.row(20), observation.positions.row(20));
}

TEST(KeypointFitterTest, RecoversKnownPosesFromTheirExactVertices) {
  std::mt19937_64 rng(kSeed + 7);
  for (int trial = 0; trial < kNumPoses / 2; ++trial) {
    const HandParams truth = RandomHand(rng);
    const PosedHand posed = Model().Pose(truth);
    KeypointFitter fitter(Model());
    const KeypointFitResult fit = fitter.FitVertices(posed.vertices, Side::kRight);
    EXPECT_LT(MpjpeMm(KeypointsOf(fit.params), posed.keypoints), kExactMpjpeMm) << "pose " << trial;
    EXPECT_LT(MpvpeMm(Model().Pose(fit.params).vertices, posed.vertices), kExactMpjpeMm)
        << "pose " << trial;
    EXPECT_LT(fit.rms_m, 1e-3 * kExactMpjpeMm) << "pose " << trial;
  }
}

TEST(KeypointFitterTest, AStreamOfNoisyVerticesComesBackCloserToTheTruth) {
  std::mt19937_64 rng(kSeed + 8);
  std::normal_distribution<float> noise(0.0f, static_cast<float>(kNoiseSigmaM));
  const HandParams from = RandomHand(rng), to = RandomHand(rng);
  KeypointFitter fitter(Model());
  double input_mm = 0.0, fitted_mm = 0.0;
  for (int t = 0; t < kNumFrames / 2; ++t) {
    HandParams truth = Blend(from, to, t / (kNumFrames / 2 - 1.0));
    truth.side = Side::kLeft;  // left hands too
    const Points3f exact = Model().Pose(truth).vertices;
    Points3f noisy = exact;
    for (Eigen::Index i = 0; i < noisy.size(); ++i) noisy.data()[i] += noise(rng);
    const KeypointFitResult fit = fitter.FitVertices(noisy, Side::kLeft);
    EXPECT_EQ(fit.params.side, Side::kLeft);
    input_mm += MpvpeMm(noisy, exact) / (kNumFrames / 2);
    fitted_mm += MpvpeMm(Model().Pose(fit.params).vertices, exact) / (kNumFrames / 2);
  }
  EXPECT_LT(fitted_mm, input_mm);
}

TEST(KeypointFitterTest, VerticesOfAnotherModelAreRefused) {
  KeypointFitter fitter(Model());
  const Points3f fewer = Model().Pose(HandParams{}).vertices.topRows(Model().num_vertices() - 1);
  try {
    fitter.FitVertices(fewer, Side::kRight);
    FAIL() << "a vertex count other than the model's was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(std::to_string(Model().num_vertices())), std::string::npos)
        << e.what();
  }
}

TEST(KeypointFitterTest, ALeftHandIsFittedAsTheMirrorOfARightOne) {
  std::mt19937_64 rng(kSeed + 3);
  const HandParams right = RandomHand(rng);
  const HandParams left = Mirrored(right);
  KeypointObservation observation;
  observation.positions = KeypointsOf(left);
  observation.side = Side::kLeft;
  KeypointFitter fitter(Model());
  const KeypointFitResult fit = fitter.Fit(observation);
  EXPECT_EQ(fit.params.side, Side::kLeft);
  EXPECT_LT(MpjpeMm(KeypointsOf(fit.params), observation.positions), kExactMpjpeMm);
}

TEST(KeypointFitterTest, AGivenShapeIsHeld) {
  std::mt19937_64 rng(kSeed + 4);
  const HandParams truth = RandomHand(rng);
  KeypointFitter fitter(Model());
  fitter.SetShape(truth.betas);
  KeypointObservation observation;
  observation.positions = KeypointsOf(truth);
  const KeypointFitResult fit = fitter.Fit(observation);
  EXPECT_EQ(fit.params.betas, truth.betas);
  EXPECT_LT(MpjpeMm(KeypointsOf(fit.params), observation.positions), kExactMpjpeMm);
}

TEST(KeypointFitterTest, RejectsTooFewKeypointsAndBadConfidences) {
  KeypointFitter fitter(Model());
  KeypointObservation observation;
  observation.positions = KeypointsOf(HandParams{});
  observation.confidence.fill(0.0);
  observation.confidence[0] = observation.confidence[1] = 1.0;
  try {
    fitter.Fit(observation);
    FAIL() << "two keypoints were accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("too few keypoints"), std::string::npos) << e.what();
  }
  observation.confidence.fill(1.0);
  observation.confidence[5] = 1.5;
  EXPECT_THROW(fitter.Fit(observation), std::invalid_argument);
  observation.confidence[5] = 1.0;
  observation.positions(4, 1) = std::numeric_limits<double>::infinity();
  EXPECT_THROW(fitter.Fit(observation), std::invalid_argument);
}

TEST(KeypointFitterTest, OptionsNameTheFieldOutOfRange) {
  KeypointFitterOptions options;
  options.keypoint_sigma_m = 0.0;
  const Status status = options.Validate();
  ASSERT_FALSE(status.ok());
  EXPECT_NE(status.message().find("keypoint_sigma_m"), std::string::npos);
  EXPECT_THROW(KeypointFitter(Model(), options), std::invalid_argument);
  EXPECT_TRUE(KeypointFitterOptions{}.Validate().ok());
}

}  // namespace
}  // namespace toch
