#include "toch/filter/jitter_estimator.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace toch::filter {
namespace {

constexpr int kFrames = 120;

/// A hand moving smoothly at 30 Hz: the wrist drifts 0.3 m/s along x while turning, the
/// fingers flex and extend at about 1 Hz.
HandParams SmoothHand(int t) {
  HandParams h;
  const double s = t / 30.0;
  h.trans = {0.3 * s, 0.05 * std::sin(2.0 * s), 0.4};
  h.pose[1] = 0.5 * std::sin(1.5 * s);
  for (int k = 1; k < kNumJoints; ++k) h.pose[3 * k + 2] = 0.4 + 0.3 * std::sin(6.0 * s + k);
  return h;
}

struct Sigmas {
  double trans_m, orient_rad, articulation_rad;
};

JitterEstimate EstimateOver(const Sigmas& sigmas, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> unit(0.0, 1.0);
  JitterEstimator estimator(kFrames);
  for (int t = 0; t < kFrames; ++t) {
    HandParams h = SmoothHand(t);
    for (double& x : h.trans) x += sigmas.trans_m * unit(rng);
    for (int i = 0; i < 3; ++i) h.pose[i] += sigmas.orient_rad * unit(rng);
    for (int i = 3; i < kNumPose; ++i) h.pose[i] += sigmas.articulation_rad * unit(rng);
    estimator.Add(h);
  }
  return *estimator.Estimate();
}

TEST(JitterEstimatorTest, RecoversTheNoiseOfEachGroupOnAMovingHand) {
  for (const Sigmas& truth : {Sigmas{0.01, 0.0, 0.0}, Sigmas{0.0, 0.0, 0.083},
                              Sigmas{0.01, 0.05, 0.083}, Sigmas{0.002, 0.01, 0.02}}) {
    const JitterEstimate e = EstimateOver(truth, 3);
    const auto near = [](double got, double want) {
      // Motion adds under 1 mm and 0.01 rad to a noiseless group; a noisy one within 20 %.
      return want == 0.0 ? got < 0.01 * 0.1 + 0.001 : std::abs(got - want) < 0.2 * want;
    };
    EXPECT_TRUE(near(e.trans_m, truth.trans_m)) << e.trans_m << " vs " << truth.trans_m;
    EXPECT_TRUE(near(e.global_orient_rad, truth.orient_rad))
        << e.global_orient_rad << " vs " << truth.orient_rad;
    EXPECT_TRUE(near(e.articulation_rad, truth.articulation_rad))
        << e.articulation_rad << " vs " << truth.articulation_rad;
  }
}

TEST(JitterEstimatorTest, ANoiselessSmoothHandHasAlmostNoJitter) {
  const JitterEstimate e = EstimateOver({0.0, 0.0, 0.0}, 1);
  EXPECT_LT(e.trans_m, 1e-4);
  EXPECT_LT(e.global_orient_rad, 1e-3);
  EXPECT_LT(e.articulation_rad, 1e-2);
}

TEST(JitterEstimatorTest, NeedsFramesAndForgetsThemOnReset) {
  JitterEstimator estimator(30);
  for (int t = 0; t < 4; ++t) {
    EXPECT_FALSE(estimator.Estimate().has_value()) << t;
    estimator.Add(SmoothHand(t));
  }
  EXPECT_FALSE(estimator.Estimate(5).has_value());
  EXPECT_TRUE(estimator.Estimate(3).has_value());
  estimator.Add(SmoothHand(4));
  EXPECT_TRUE(estimator.Estimate().has_value());
  estimator.Reset();
  EXPECT_FALSE(estimator.Estimate(3).has_value());
}

TEST(JitterEstimatorTest, TheWindowForgetsOldNoise) {
  std::mt19937_64 rng(9);
  std::normal_distribution<double> noise(0.0, 0.02);
  JitterEstimator estimator(30);
  for (int t = 0; t < 60; ++t) {
    HandParams h = SmoothHand(t);
    for (double& x : h.trans) x += noise(rng);
    estimator.Add(h);
  }
  EXPECT_GT(estimator.Estimate()->trans_m, 0.015);
  for (int t = 60; t < 95; ++t) estimator.Add(SmoothHand(t));
  EXPECT_LT(estimator.Estimate()->trans_m, 1e-4);
}

}  // namespace
}  // namespace toch::filter
