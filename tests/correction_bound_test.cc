#include "toch/filter/correction_bound.h"

#include <gtest/gtest.h>

#include <cmath>

#include "toch/core/metrics.h"
#include "toch/core/so3.h"
#include "toch/filter/correspondence_gate.h"
#include "toch/filter/refiner.h"

namespace toch::filter {
namespace {

constexpr double kExact = 1e-12;

HandParams SomeHand() {
  HandParams h;
  for (int i = 0; i < kNumPose; ++i) h.pose[i] = 0.05 * std::sin(1.0 + i);
  h.trans = {0.01, -0.02, 0.03};
  h.betas[0] = 0.5;
  return h;
}

TEST(CorrectionBoundTest, TheAllowedCorrectionIsTheFloorPlusTheNoiseTimesItsMultiple) {
  CorrectionBoundOptions o;
  o.floor_m = 0.01;
  o.noise_multiple = 3.0;
  EXPECT_DOUBLE_EQ(AllowedCorrection(0.0, o), 0.01);
  EXPECT_DOUBLE_EQ(AllowedCorrection(0.002, o), 0.016);
}

TEST(CorrectionBoundTest, BlendingMovesEachRotationAlongItsGeodesicAndTheRestLinearly) {
  const HandParams a = SomeHand();
  HandParams b = a;
  b.pose[3 * 4 + 2] += 0.6;  // One joint turns 0.6 rad further about its z axis.
  b.trans = {0.03, 0.0, 0.01};
  b.betas[0] = -0.5;
  const HandParams at0 = BlendHands(a, b, 0.0);
  const HandParams at1 = BlendHands(a, b, 1.0);
  for (int i = 0; i < kNumPose; ++i) {
    EXPECT_NEAR(at0.pose[i], a.pose[i], kExact) << i;
    EXPECT_NEAR(at1.pose[i], b.pose[i], 1e-9) << i;
  }
  const HandParams half = BlendHands(a, b, 0.5);
  // Halfway along the geodesic: the relative rotation from `a` is half of that to `b`.
  const auto joint = [](const HandParams& h, int j) {
    return so3::Exp(Eigen::Vector3d(h.pose[3 * j], h.pose[3 * j + 1], h.pose[3 * j + 2]));
  };
  const double full = so3::Log(joint(a, 4).transpose() * joint(b, 4)).norm();
  const double halfway = so3::Log(joint(a, 4).transpose() * joint(half, 4)).norm();
  EXPECT_NEAR(halfway, 0.5 * full, 1e-9);
  EXPECT_NEAR(so3::Log(joint(half, 4).transpose() * joint(b, 4)).norm(), 0.5 * full, 1e-9);
  EXPECT_NEAR(half.trans[0], 0.02, kExact);
  EXPECT_NEAR(half.trans[1], -0.01, kExact);
  EXPECT_NEAR(half.betas[0], 0.0, kExact);
  EXPECT_EQ(half.side, a.side);
}

TEST(CorrectionBoundTest, ACorrectionPastTheBoundIsScaledBackToIt) {
  const HandModel& model = HandModel::Default();
  const SkinningModel skinning(model);
  const HandParams tracked = SomeHand();
  HandParams refined = tracked;
  refined.trans[1] += 0.020;  // A 20 mm correction: every keypoint moves 20 mm.

  const BoundedCorrection within = BoundCorrection(skinning, tracked, refined, 0.030);
  EXPECT_EQ(within.scale, 1.0);
  EXPECT_NEAR(within.size_m, 0.020, 1e-9);
  EXPECT_EQ(within.hand.trans, refined.trans);

  const BoundedCorrection bounded = BoundCorrection(skinning, tracked, refined, 0.010);
  EXPECT_NEAR(bounded.scale, 0.5, 1e-9);
  EXPECT_NEAR(bounded.size_m, 0.020, 1e-9);
  EXPECT_NEAR(1e-3 * MpjpeMm(model.Pose(bounded.hand).keypoints, model.Pose(tracked).keypoints),
              0.010, 1e-9);
}

TEST(CorrectionBoundTest, OptionsNameTheBrokenRule) {
  CorrectionBoundOptions o;
  EXPECT_TRUE(o.Validate().ok());
  o.floor_m = 0.0;
  EXPECT_EQ(o.Validate().message(),
            "CorrectionBoundOptions::floor_m = 0. Violated constraint: 0 < floor_m < inf");
  o = CorrectionBoundOptions{};
  o.noise_multiple = -1.0;
  EXPECT_NE(o.Validate().message().find("noise_multiple"), std::string::npos);
  o = CorrectionBoundOptions{};
  o.finger_lever_m = std::nan("");
  EXPECT_NE(o.Validate().message().find("finger_lever_m"), std::string::npos);
}

TEST(CorrespondenceGateTest, GrowsFromItsFloorWithTheNoise) {
  CorrespondenceGateOptions o;
  o.floor_m = 0.01;
  o.noise_multiple = 0.75;
  EXPECT_DOUBLE_EQ(GateDistance(0.0, o), 0.01);
  EXPECT_DOUBLE_EQ(GateDistance(0.02, o), 0.025);
  o.floor_m = 0.0;
  EXPECT_EQ(o.Validate().message(),
            "CorrespondenceGateOptions::floor_m = 0. Violated constraint: 0 < floor_m < inf");
  o.floor_m = 0.01;
  o.noise_multiple = -1.0;
  EXPECT_EQ(o.Validate().message(),
            "CorrespondenceGateOptions::noise_multiple = -1. Violated constraint: 0 <= "
            "noise_multiple < inf");
  RefinerOptions refiner;
  refiner.gate = o;
  EXPECT_FALSE(refiner.Validate().ok());
}

}  // namespace
}  // namespace toch::filter
