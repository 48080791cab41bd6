#include "toch/core/template_map.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "test_hands.h"
#include "toch/core/raycast.h"

namespace toch {
namespace {

using ::toch::testing::ReshapedHand;

struct Errors {
  double mean = 0.0;
  double max = 0.0;
};

Errors PerVertex(const Points3f& got, const Points3f& want) {
  const Eigen::VectorXf e = (got - want).rowwise().norm();
  return {static_cast<double>(e.mean()), static_cast<double>(e.maxCoeff())};
}

TEST(TemplateFingerprint, IsStableAndTellsTemplatesApart) {
  const HandModel copy(HandModel::Default().data(), "copy");
  EXPECT_EQ(TemplateFingerprint(copy), TemplateFingerprint(HandModel::Default()));
  EXPECT_NE(TemplateFingerprint(ReshapedHand()), TemplateFingerprint(HandModel::Default()));
  EXPECT_EQ(TemplateFingerprint(HandModel::Default()).rfind("fnv1a64:", 0), 0u);
}

TEST(TemplateMap, SameTemplateIsTheExactIdentity) {
  RayDevice device;
  const HandModel copy(HandModel::Default().data(), "copy");
  const TemplateMap map(device, copy, HandModel::Default());
  EXPECT_TRUE(map.identity());
  const Points3f points = Points3f::Random(7, 3);
  EXPECT_EQ(map.Forward(points), points);
  EXPECT_EQ(map.Backward(points), points);
  EXPECT_EQ(map.round_trip_rms_m(), 0.0);
}

TEST(TemplateMap, FindsTheCorrespondingVerticesOfAReshapedHand) {
  RayDevice device;
  const HandModel from = ReshapedHand();
  const HandModel& to = HandModel::Default();
  const TemplateMap map(device, from, to);
  ASSERT_FALSE(map.identity());
  // Vertex v of one template corresponds to vertex v of the other. The shapes differ by 6-13 mm
  // in size, finger lengths and girth, and the wrists by 9.6 cm.
  const Errors forward = PerVertex(map.Forward(from.data().v_template), to.data().v_template);
  const Errors backward = PerVertex(map.Backward(to.data().v_template), from.data().v_template);
  EXPECT_LT(forward.mean, 0.002);
  EXPECT_LT(forward.max, 0.008);
  EXPECT_LT(backward.mean, 0.002);
  EXPECT_LT(backward.max, 0.008);
  EXPECT_LT(map.round_trip_rms_m(), 0.002);
  EXPECT_GT(map.round_trip_rms_m(), 0.0);
}

TEST(TemplateMap, AlignsByTheBonesNotOnlyGlobally) {
  // Only the index finger is longer: a global similarity would shift every other digit, the
  // bone-wise alignment carries the index fingertip onto the other index fingertip.
  RayDevice device;
  HandModelData d = HandModel::Default().data();
  Eigen::VectorXd betas = Eigen::VectorXd::Zero(kNumBetas);
  betas(5) = 3.0;  // Index length, +18 %.
  const Eigen::VectorXd offset = d.shapedirs * betas;
  for (int v = 0; v < d.v_template.rows(); ++v) {
    d.v_template.row(v) += offset.segment<3>(3 * v).cast<float>().transpose();
  }
  const HandModel long_index(std::move(d), "long index");
  const TemplateMap map(device, long_index, HandModel::Default());
  const Points3f tips = long_index.Pose(HandParams{}).keypoints.bottomRows<5>().cast<float>();
  const Points3f want = HandModel::Default().Pose(HandParams{}).keypoints.bottomRows<5>().cast<float>();
  // The tips lie about 6 mm inside the pads, so map their closest surface points.
  RayScene from_scene(device, long_index.Template());
  RayScene to_scene(device, HandModel::Default().Template());
  Points3f from_surface(5, 3), to_surface(5, 3);
  for (int i = 0; i < 5; ++i) {
    from_surface.row(i) = from_scene.Closest(tips.row(i).transpose())->point.transpose();
    to_surface.row(i) = to_scene.Closest(want.row(i).transpose())->point.transpose();
  }
  const Errors tip = PerVertex(map.Forward(from_surface), to_surface);
  EXPECT_LT(tip.max, 0.004);
}

}  // namespace
}  // namespace toch
