#include "toch/filter/one_euro.h"

#include <gtest/gtest.h>

#include <cmath>
#include <optional>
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
  HandOneEuroFilter filter(OneEuroOptions{30.0, 0.0, 1.0, 0.0, std::nullopt});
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
  HandOneEuroFilter filter(OneEuroOptions{0.1, 0.0, 1.0, 0.0, std::nullopt});
  HandParams a, b;
  b.trans = {1.0, 0.0, 0.0};
  filter.Filter(a, 0);
  EXPECT_LT(filter.Filter(b, kFrameNs).trans[0], 0.1);  // heavily smoothed
  EXPECT_EQ(filter.Filter(b, 0).trans[0], 1.0);         // time went back: restart
  b.side = Side::kLeft;
  b.trans[0] = 2.0;
  EXPECT_EQ(filter.Filter(b, 2 * kFrameNs).trans[0], 2.0);  // side changed: restart
}

TEST(OneEuroTest, TheFingersTakeTheirOwnCutOff) {
  // The same step in the wrist's and a finger's rotation: with a finger cut-off ten times the
  // wrist's, the finger follows faster and the wrist exactly as with one cut-off for both.
  OneEuroOptions one{0.5, 0.0, 1.0, 0.0, std::nullopt};
  OneEuroOptions split = one;
  split.articulation_min_cutoff_hz = 5.0;
  OneEuroOptions fingers_only{5.0, 0.0, 1.0, 0.0, std::nullopt};
  HandOneEuroFilter a(one), b(split), c(fingers_only);
  HandParams rest, step;
  step.pose[2] = 0.4;          // wrist
  step.pose[3 * 7 + 1] = 0.4;  // a finger joint
  step.trans = {0.01, 0.0, 0.0};
  a.Filter(rest, 0);
  b.Filter(rest, 0);
  c.Filter(rest, 0);
  for (int t = 1; t < 5; ++t) {
    const HandParams out_one = a.Filter(step, t * kFrameNs);
    const HandParams out_split = b.Filter(step, t * kFrameNs);
    const HandParams out_fingers = c.Filter(step, t * kFrameNs);
    EXPECT_DOUBLE_EQ(out_split.pose[2], out_one.pose[2]) << t;
    EXPECT_DOUBLE_EQ(out_split.trans[0], out_one.trans[0]) << t;
    EXPECT_NEAR(out_split.pose[3 * 7 + 1], out_fingers.pose[3 * 7 + 1], 1e-12) << t;
    EXPECT_GT(out_split.pose[3 * 7 + 1], 2.0 * out_one.pose[3 * 7 + 1]) << t;
  }
}

TEST(OneEuroTest, ACutOffScaleIsTheFilterWithScaledCutOffs) {
  // Scaling every cut-off at rest for a step is the filter whose options have those cut-offs,
  // step for step, while the speed term (beta) and the derivative's cut-off stay.
  std::mt19937_64 rng(kSeed);
  std::normal_distribution<double> noise(0.0, 0.01);
  HandOneEuroFilter scaled(OneEuroOptions{4.0, 0.5, 1.0, 2.0, std::nullopt});
  HandOneEuroFilter halved(OneEuroOptions{2.0, 0.5, 1.0, 1.0, std::nullopt});
  HandOneEuroFilter unscaled(OneEuroOptions{4.0, 0.5, 1.0, 2.0, std::nullopt});
  double moved_apart = 0.0;
  for (int t = 0; t < 50; ++t) {
    HandParams noisy;
    noisy.trans = {noise(rng), noise(rng), noise(rng)};
    noisy.pose[1] = 10.0 * noise(rng);
    noisy.pose[3 * 5 + 2] = 10.0 * noise(rng);
    noisy.betas[0] = noise(rng);
    const HandParams a = scaled.Filter(noisy, t * kFrameNs, 0.5);
    const HandParams b = halved.Filter(noisy, t * kFrameNs);
    const HandParams c = unscaled.Filter(noisy, t * kFrameNs);
    for (int i = 0; i < kNumPose; ++i) EXPECT_DOUBLE_EQ(a.pose[i], b.pose[i]) << t << " " << i;
    for (int i = 0; i < 3; ++i) EXPECT_DOUBLE_EQ(a.trans[i], b.trans[i]) << t;
    EXPECT_DOUBLE_EQ(a.betas[0], b.betas[0]) << t;
    moved_apart +=
        std::abs(a.trans[0] - c.trans[0]) + std::abs(a.pose[3 * 5 + 2] - c.pose[3 * 5 + 2]);
  }
  EXPECT_GT(moved_apart, 0.01);  // the scale does change the output
}

TEST(OneEuroTest, OptionsAreValidated) {
  EXPECT_TRUE(OneEuroOptions{}.Validate().ok());
  const Status s = OneEuroOptions{-1.0, 0.0, 1.0, 0.0, std::nullopt}.Validate();
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("OneEuroOptions::min_cutoff_hz = -1"), std::string::npos);
  EXPECT_THROW(HandOneEuroFilter(OneEuroOptions{1.0, -2.0, 1.0, 0.0, std::nullopt}),
               std::invalid_argument);
  const Status articulation = OneEuroOptions{1.0, 0.0, 1.0, -1.0, std::nullopt}.Validate();
  ASSERT_FALSE(articulation.ok());
  EXPECT_NE(articulation.message().find("articulation_min_cutoff_hz"), std::string::npos);
  EXPECT_TRUE((OneEuroOptions{1.0, 0.0, 1.0, 0.0, std::nullopt}.Validate().ok()));
}

TEST(OneEuroTest, AdaptiveCutoffsFollowTheStreamsOwnJitter) {
  OneEuroOptions options{2.0, 0.0, 1.0, 2.0, std::nullopt};
  options.adaptation = OneEuroOptions::NoiseAdaptation{};
  options.adaptation->trans_m = 0.01;
  options.adaptation->articulation_rad = 0.05;
  HandOneEuroFilter fixed(OneEuroOptions{2.0, 0.0, 1.0, 2.0, std::nullopt});
  HandOneEuroFilter clean(options), wrist_noise(options), finger_noise(options);
  std::mt19937_64 rng(kSeed);
  std::normal_distribution<double> unit(0.0, 1.0);
  double clean_lag = 0.0, fixed_lag = 0.0;
  for (int t = 0; t < 90; ++t) {
    HandParams hand;
    hand.trans = {0.01 * t, 0.0, 0.4};  // 0.3 m/s
    hand.pose[3 * 2 + 2] = 0.02 * t;
    HandParams noisy_wrist = hand, noisy_fingers = hand;
    for (double& x : noisy_wrist.trans) x += 0.01 * unit(rng);  // the reference noise
    for (int i = 3; i < kNumPose; ++i) noisy_fingers.pose[i] += 0.4 * unit(rng);  // 8 x
    const HandParams a = clean.Filter(hand, t * kFrameNs);
    const HandParams b = fixed.Filter(hand, t * kFrameNs);
    wrist_noise.Filter(noisy_wrist, t * kFrameNs);
    finger_noise.Filter(noisy_fingers, t * kFrameNs);
    if (t < 30) continue;
    clean_lag += std::abs(a.trans[0] - hand.trans[0]);
    fixed_lag += std::abs(b.trans[0] - hand.trans[0]);
  }
  // A clean stream opens the cut-offs to their bound, and lags less than the fixed filter.
  EXPECT_DOUBLE_EQ(clean.wrist_cutoff_hz(), options.adaptation->highest_cutoff_hz);
  EXPECT_DOUBLE_EQ(clean.articulation_cutoff_hz(), options.adaptation->highest_cutoff_hz);
  EXPECT_LT(clean_lag, 0.25 * fixed_lag);
  // Noise at the reference keeps the configured cut-off (within the estimate's spread).
  EXPECT_NEAR(wrist_noise.wrist_cutoff_hz(), 2.0, 0.5);
  EXPECT_DOUBLE_EQ(wrist_noise.articulation_cutoff_hz(), options.adaptation->highest_cutoff_hz);
  // Eight times the reference noise: a quarter of the cut-off ((1/8)^(2/3)).
  EXPECT_NEAR(finger_noise.articulation_cutoff_hz(), 0.5, 0.15);
  EXPECT_DOUBLE_EQ(finger_noise.wrist_cutoff_hz(), options.adaptation->highest_cutoff_hz);
  // A fixed filter reports its configured cut-offs.
  EXPECT_DOUBLE_EQ(fixed.wrist_cutoff_hz(), 2.0);
  EXPECT_DOUBLE_EQ(fixed.articulation_cutoff_hz(), 2.0);
  // A reset forgets the stream: the configured cut-offs until the jitter is estimated again.
  finger_noise.Reset();
  EXPECT_DOUBLE_EQ(finger_noise.articulation_cutoff_hz(), 2.0);
}

TEST(OneEuroTest, AdaptationOptionsAreValidated) {
  OneEuroOptions options;
  options.adaptation = OneEuroOptions::NoiseAdaptation{};
  EXPECT_TRUE(options.Validate().ok());
  options.adaptation->articulation_rad = 0.0;
  EXPECT_NE(options.Validate().message().find("adaptation.articulation_rad"), std::string::npos);
  options.adaptation = OneEuroOptions::NoiseAdaptation{};
  options.adaptation->lowest_cutoff_hz = 20.0;
  EXPECT_NE(options.Validate().message().find("lowest_cutoff_hz <= highest_cutoff_hz"),
            std::string::npos);
  options.adaptation = OneEuroOptions::NoiseAdaptation{};
  options.adaptation->window_frames = 2;
  EXPECT_THROW(HandOneEuroFilter{options}, std::invalid_argument);
}

}  // namespace
}  // namespace toch::filter
