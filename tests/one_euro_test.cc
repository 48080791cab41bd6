#include "toch/filter/one_euro.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace toch::filter {
namespace {

constexpr std::int64_t kFrameNs = 33'333'333;  // 30 Hz
constexpr int kFrames = 300;
constexpr uint64_t kSeed = 5;

TEST(OneEuroTest, FirstFramePassesThroughAndAConstantSignalStays) {
  HandOneEuroFilter filter;
  HandParams p;
  p.pose[5] = 0.7;
  p.trans = {0.1, 0.2, 0.3};
  for (int t = 0; t < 10; ++t) {
    const HandParams out = filter.Filter(p, t * kFrameNs);
    EXPECT_NEAR(out.pose[5], 0.7, 1e-12);
    EXPECT_NEAR(out.trans[2], 0.3, 1e-12);
  }
}

TEST(OneEuroTest, ReducesIidJitterOnTranslationAndRotation) {
  std::mt19937_64 rng(kSeed);
  std::normal_distribution<double> noise(0.0, 0.01);
  HandOneEuroFilter filter;
  double raw_error = 0.0, filtered_error = 0.0, raw_angle = 0.0, filtered_angle = 0.0;
  for (int t = 0; t < kFrames; ++t) {
    HandParams clean;
    clean.trans[0] = 0.05 * std::sin(0.02 * t);
    clean.pose[3 * 4 + 2] = 0.5 + 0.2 * std::sin(0.03 * t);
    HandParams noisy = clean;
    noisy.trans[0] += noise(rng);
    noisy.pose[3 * 4 + 2] += 5.0 * noise(rng);
    const HandParams out = filter.Filter(noisy, t * kFrameNs);
    if (t < 30) continue;  // Let the filter settle.
    raw_error += std::abs(noisy.trans[0] - clean.trans[0]);
    filtered_error += std::abs(out.trans[0] - clean.trans[0]);
    raw_angle += std::abs(noisy.pose[14] - clean.pose[14]);
    filtered_angle += std::abs(out.pose[14] - clean.pose[14]);
  }
  EXPECT_LT(filtered_error, 0.5 * raw_error);
  // The joint moves faster than the translation, so the filter's lag costs more of the gain.
  EXPECT_LT(filtered_angle, 0.7 * raw_angle);
}

TEST(OneEuroTest, RotationsDoNotWrapAtPi) {
  // A joint spinning through pi about z: axis-angle coordinates jump from +pi to -pi.
  HandOneEuroFilter filter(OneEuroOptions{30.0, 0.0, 1.0});
  for (int t = 0; t < 60; ++t) {
    const double angle = 2.9 + 0.01 * t;
    HandParams p;
    p.pose[2] = std::remainder(angle, 2 * 3.14159265358979);
    const HandParams out = filter.Filter(p, t * kFrameNs);
    const Eigen::AngleAxisd got(
        out.pose[2] == 0 && out.pose[0] == 0 && out.pose[1] == 0
            ? 0.0
            : Eigen::Vector3d(out.pose[0], out.pose[1], out.pose[2]).norm(),
        Eigen::Vector3d(out.pose[0], out.pose[1], out.pose[2]).normalized());
    const Eigen::Matrix3d want =
        Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    // A high cut-off tracks closely: within a few hundredths of a radian, never the wrong way.
    EXPECT_LT(Eigen::AngleAxisd(got.toRotationMatrix().transpose() * want).angle(), 0.05) << t;
  }
}

TEST(OneEuroTest, RestartsOnTimeGoingBackOrASideChange) {
  HandOneEuroFilter filter(OneEuroOptions{0.1, 0.0, 1.0});
  HandParams a, b;
  b.trans = {1.0, 0.0, 0.0};
  filter.Filter(a, 0);
  EXPECT_LT(filter.Filter(b, kFrameNs).trans[0], 0.1);  // heavily smoothed
  EXPECT_EQ(filter.Filter(b, 0).trans[0], 1.0);         // time went back: restart
  b.side = Side::kLeft;
  b.trans[0] = 2.0;
  EXPECT_EQ(filter.Filter(b, 2 * kFrameNs).trans[0], 2.0);  // side changed: restart
}

TEST(OneEuroTest, OptionsAreValidated) {
  EXPECT_TRUE(OneEuroOptions{}.Validate().ok());
  const Status s = OneEuroOptions{-1.0, 0.0, 1.0}.Validate();
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("OneEuroOptions::min_cutoff_hz = -1"), std::string::npos);
  EXPECT_THROW(HandOneEuroFilter(OneEuroOptions{1.0, -2.0, 1.0}), std::invalid_argument);
}

}  // namespace
}  // namespace toch::filter
