#include "toch/filter/field_fusion.h"

#include <gtest/gtest.h>

#include <cmath>

namespace toch::filter {
namespace {

/// Four object points: 0 in both fields, 1 only observed, 2 only denoised, 3 in neither.
struct Fields {
  DenoisedField observed;
  DenoisedField network;
};

Fields FourPoints() {
  Fields f;
  f.observed.c_prob = Eigen::Vector4f(1, 1, 0, 0);
  f.observed.d = Eigen::Vector4f(0.004f, 0.001f, 0, 0);
  f.observed.y = Points3f::Zero(4, 3);
  f.observed.y.row(0) << 0.01f, 0.0f, 0.0f;
  f.observed.y.row(1) << 0.0f, 0.02f, 0.0f;
  f.observed.queried = {0, 1, 2, 3};
  f.network.c_prob = Eigen::Vector4f(0.5f, 0, 0.8f, 0);
  f.network.d = Eigen::Vector4f(0.0f, 0, -0.002f, 0);
  f.network.y = Points3f::Zero(4, 3);
  f.network.y.row(0) << 0.03f, 0.0f, 0.0f;
  f.network.y.row(2) << 0.0f, 0.0f, 0.05f;
  f.network.queried = {0, 2};
  return f;
}

TEST(FieldFusion, ShareZeroIsTheObservedFieldAndOneIsTheDenoisedWhereItHasCorrespondences) {
  const Fields f = FourPoints();
  const DenoisedField observed = FuseFields(f.observed, f.network, 0.0);
  EXPECT_EQ(observed.c_prob, f.observed.c_prob);
  EXPECT_EQ(observed.d, f.observed.d);
  EXPECT_EQ(observed.y, f.observed.y);
  EXPECT_EQ(observed.queried, f.observed.queried);

  const DenoisedField network = FuseFields(f.observed, f.network, 1.0);
  EXPECT_EQ(network.c_prob, f.network.c_prob);
  for (int i : {0, 2}) {
    EXPECT_FLOAT_EQ(network.d(i), f.network.d(i));
    for (int k = 0; k < 3; ++k) EXPECT_FLOAT_EQ(network.y(i, k), f.network.y(i, k));
  }
}

TEST(FieldFusion, BlendsEachPointByTheShares) {
  const Fields f = FourPoints();
  const DenoisedField fused = FuseFields(f.observed, f.network, 0.5);
  // Point 0: half of each field.
  EXPECT_FLOAT_EQ(fused.c_prob(0), 0.75f);
  EXPECT_FLOAT_EQ(fused.d(0), 0.002f);
  EXPECT_FLOAT_EQ(fused.y(0, 0), 0.02f);
  // The share, not the network's confidence, weighs the two correspondences.
  const DenoisedField quarter = FuseFields(f.observed, f.network, 0.25);
  EXPECT_FLOAT_EQ(quarter.d(0), 0.003f);
  EXPECT_FLOAT_EQ(quarter.y(0, 0), 0.015f);
  // A correspondence one field has keeps its place, at half its probability.
  EXPECT_FLOAT_EQ(fused.c_prob(1), 0.5f);
  EXPECT_FLOAT_EQ(fused.d(1), 0.001f);
  EXPECT_FLOAT_EQ(fused.y(1, 1), 0.02f);
  EXPECT_FLOAT_EQ(fused.c_prob(2), 0.4f);
  EXPECT_FLOAT_EQ(fused.d(2), -0.002f);
  EXPECT_FLOAT_EQ(fused.y(2, 2), 0.05f);
  EXPECT_EQ(fused.c_prob(3), 0.0f);
}

TEST(FieldFusion, TheNetworksShareGrowsWithTheStreamsNoise) {
  const FieldFusionOptions options;
  EXPECT_EQ(NetworkShare(0.0, options), 0.0);
  EXPECT_DOUBLE_EQ(NetworkShare(options.network_sigma_m, options), 0.5);
  double previous = 0.0;
  for (double noise : {0.001, 0.004, 0.016, 0.064}) {
    const double w = NetworkShare(noise, options);
    EXPECT_GT(w, previous);
    EXPECT_LT(w, 1.0);
    previous = w;
  }
  FieldFusionOptions off;
  off.enabled = false;
  EXPECT_EQ(NetworkShare(0.0, off), 1.0);
}

TEST(FieldFusion, SurfaceNoiseAddsTheRotationsTimesTheirLevers) {
  FieldFusionOptions options;
  options.wrist_lever_m = 0.1;
  options.finger_lever_m = 0.05;
  JitterEstimate jitter;
  jitter.trans_m = 0.003;
  EXPECT_DOUBLE_EQ(SurfaceNoise(jitter, options), 0.003);
  jitter.global_orient_rad = 0.04;  // 4 mm at the lever.
  EXPECT_DOUBLE_EQ(SurfaceNoise(jitter, options), 0.005);
  jitter.articulation_rad = 0.2;  // 10 mm at the lever.
  EXPECT_NEAR(SurfaceNoise(jitter, options), std::sqrt(0.005 * 0.005 + 0.01 * 0.01), 1e-15);
}

TEST(FieldFusion, OptionsNameTheBrokenRule) {
  FieldFusionOptions options;
  EXPECT_TRUE(options.Validate().ok());
  options.network_sigma_m = 0.0;
  EXPECT_NE(options.Validate().message().find("network_sigma_m"), std::string::npos);
  options = {};
  options.finger_lever_m = -0.01;
  EXPECT_NE(options.Validate().message().find("finger_lever_m"), std::string::npos);
  options = {};
  options.wrist_lever_m = std::nan("");
  EXPECT_FALSE(options.Validate().ok());
}

}  // namespace
}  // namespace toch::filter
