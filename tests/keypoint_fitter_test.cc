#include "toch/filter/keypoint_fitter.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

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

/// A hand pose a tracker could report: a random orientation, fingers bent by up to about 0.5 rad
/// per axis, a random shape and position.
HandParams RandomHand(std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  HandParams p;
  for (int i = 0; i < 3; ++i) p.pose[i] = 1.2 * normal(rng);
  for (int i = 3; i < kNumPose; ++i) p.pose[i] = 0.25 * normal(rng);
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
