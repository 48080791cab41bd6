// Tests of the grasp planner's parts: force closure on textbook cases, the hand's anatomy, and the
// acceptance rules on small cases (a cylinder wrap, a one-sided claw).

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "toch/core/hand_model.h"
#include "toch/core/primitives.h"
#include "toch/core/raycast.h"
#include "toch/core/sampling.h"
#include "toch/replay/force_closure.h"
#include "toch/replay/grasp_pictures.h"
#include "toch/replay/grasp_planner.h"
#include "toch/replay/grasp_quality.h"
#include "toch/replay/grasp_taxonomy.h"
#include "toch/replay/hand_anatomy.h"
#include "toch/replay/objects.h"

namespace toch::replay {
namespace {

constexpr double kFriction = 0.5;
/// The half width of the box of the textbook cases, metres.
constexpr double kHalfWidthM = 0.03;
constexpr std::uint64_t kSeed = 20261218;
/// Surface points tried for a cylinder wrap.
constexpr int kWrapAttempts = 24;

ForceClosureOptions Friction(double mu) {
  ForceClosureOptions o;
  o.friction = mu;
  return o;
}

TEST(ForceClosure, AntipodalPinchHolds) {
  // Two soft fingers pressing opposite faces of a box through its centre.
  const std::vector<GraspContact> pinch = {{Vec3d(kHalfWidthM, 0, 0), Vec3d::UnitX()},
                                           {Vec3d(-kHalfWidthM, 0, 0), -Vec3d::UnitX()}};
  EXPECT_TRUE(IsForceClosure(pinch, Vec3d::Zero(), kHalfWidthM, Friction(kFriction)));
}

TEST(ForceClosure, TwoContactsOnOneFaceDoNotHold) {
  const std::vector<GraspContact> one_face = {{Vec3d(kHalfWidthM, 0.01, 0), Vec3d::UnitX()},
                                              {Vec3d(kHalfWidthM, -0.01, 0.01), Vec3d::UnitX()}};
  EXPECT_FALSE(IsForceClosure(one_face, Vec3d::Zero(), kHalfWidthM, Friction(kFriction)));
}

TEST(ForceClosure, AntipodalPinchOfHardPointsCannotResistTwist) {
  // Without torsional friction nothing resists a torque about the line joining the contacts.
  ForceClosureOptions hard = Friction(kFriction);
  hard.torsion_radius_m = 0.0;
  const std::vector<GraspContact> pinch = {{Vec3d(kHalfWidthM, 0, 0), Vec3d::UnitX()},
                                           {Vec3d(-kHalfWidthM, 0, 0), -Vec3d::UnitX()}};
  EXPECT_FALSE(IsForceClosure(pinch, Vec3d::Zero(), kHalfWidthM, hard));
}

TEST(ForceClosure, OffsetPinchBeyondTheFrictionConeFails) {
  // The line joining the contacts makes 39.8° with the faces' normal, outside the friction cones
  // (half angle atan 0.5 = 26.6°): the pair slips along the faces.
  const std::vector<GraspContact> offset = {{Vec3d(kHalfWidthM, 0.025, 0), Vec3d::UnitX()},
                                            {Vec3d(-kHalfWidthM, -0.025, 0), -Vec3d::UnitX()}};
  EXPECT_FALSE(IsForceClosure(offset, Vec3d::Zero(), kHalfWidthM, Friction(kFriction)));
  // With friction 1.2 (half angle 50.2°) the line lies inside both cones, and the pair holds.
  EXPECT_TRUE(IsForceClosure(offset, Vec3d::Zero(), kHalfWidthM, Friction(1.2)));
}

TEST(ForceClosure, TripodOnASphereHolds) {
  std::vector<GraspContact> tripod;
  for (int k = 0; k < 3; ++k) {
    const double a = 2.0 * 3.14159265358979323846 * k / 3.0;
    const Vec3d n(std::cos(a), std::sin(a), 0.0);
    tripod.push_back({kHalfWidthM * n, n});
  }
  EXPECT_TRUE(IsForceClosure(tripod, Vec3d::Zero(), kHalfWidthM, Friction(kFriction)));
  tripod.pop_back();
  // Two contacts 120° apart push the object away.
  EXPECT_FALSE(IsForceClosure(tripod, Vec3d::Zero(), kHalfWidthM, Friction(kFriction)));
}

TEST(ForceClosure, BadOptionsAreNamed) {
  ForceClosureOptions o;
  o.friction = -1.0;
  EXPECT_FALSE(o.Validate().ok());
  EXPECT_EQ(o.Validate().message().rfind("ForceClosureOptions::friction = -1. Violated", 0), 0u);
  EXPECT_THROW(IsForceClosure({}, Vec3d::Zero(), 0.03, o), std::invalid_argument);
  EXPECT_THROW(IsForceClosure({}, Vec3d::Zero(), 0.0), std::invalid_argument);
  EXPECT_FALSE(IsForceClosure({{Vec3d::Zero(), Vec3d::UnitX()}}, Vec3d::Zero(), 0.03));
}

TEST(HandAnatomy, RestHandDoesNotPenetrateItself) {
  const HandAnatomy anatomy(HandModel::Default());
  const SelfPenetration pen = anatomy.Measure(HandModel::Default().Pose(HandParams{}).vertices);
  EXPECT_EQ(pen.num_vertices, 0) << "vertex " << pen.vertex << " in part " << pen.part << " by "
                                 << pen.max_depth_m;
}

TEST(HandAnatomy, AFingertipPressedIntoThePalmIsFound) {
  // The index finger curled at its limits and beyond, into the palm.
  const HandAnatomy anatomy(HandModel::Default());
  Articulation fist{};
  fist[0].flexion = {2.2, 2.4, 1.8};
  HandParams hand;
  anatomy.SetArticulation(fist, hand);
  const SelfPenetration pen = anatomy.Measure(HandModel::Default().Pose(hand).vertices);
  EXPECT_GT(pen.max_depth_m, 0.002);
  EXPECT_GT(pen.num_vertices, 0);
}

TEST(HandAnatomy, NailsAreDorsalAndPadsPalmar) {
  const HandModel& model = HandModel::Default();
  const HandAnatomy anatomy(model);
  for (int digit = 0; digit < kNumDigits; ++digit) {
    const auto& distal = anatomy.part_vertices()[static_cast<std::size_t>(JointOf(digit, 2))];
    ASSERT_FALSE(distal.empty());
    ASSERT_FALSE(anatomy.pads()[static_cast<std::size_t>(JointOf(digit, 2))].empty());
    int dorsal = 0;
    for (int v : distal) dorsal += anatomy.IsDorsal(v);
    EXPECT_GT(dorsal, 0) << "digit " << digit;
    EXPECT_LT(dorsal, static_cast<int>(distal.size())) << "digit " << digit;
  }
  // The index nail faces +y at rest, the pad -y.
  int top = -1, bottom = -1;
  for (int v : anatomy.part_vertices()[static_cast<std::size_t>(JointOf(0, 2))]) {
    const float y = model.data().v_template(v, 1);
    if (top < 0 || y > model.data().v_template(top, 1)) top = v;
    if (bottom < 0 || y < model.data().v_template(bottom, 1)) bottom = v;
  }
  EXPECT_TRUE(anatomy.IsDorsal(top));
  EXPECT_FALSE(anatomy.IsDorsal(bottom));
  EXPECT_FALSE(anatomy.palm_surface().empty());
}

TEST(HandAnatomy, LimitsAreOrdered) {
  for (int d = 0; d < kNumDigits; ++d) {
    for (int k = 0; k < 3; ++k) EXPECT_LT(FlexionRange(d, k).min, FlexionRange(d, k).max);
    EXPECT_LT(AbductionRange(d).min, AbductionRange(d).max);
  }
  Articulation wild{};
  wild[1].flexion = {5.0, -5.0, 0.5};
  const Articulation clamped = Clamped(wild);
  EXPECT_EQ(clamped[1].flexion[0], FlexionRange(1, 0).max);
  EXPECT_EQ(clamped[1].flexion[1], FlexionRange(1, 1).min);
  EXPECT_EQ(clamped[1].flexion[2], 0.5);
}

TEST(GraspTaxonomy, NamesAreSnakeCaseAndParse) {
  const std::vector<std::string> expected = {
      "large_wrap", "medium_wrap", "power_sphere", "precision_tripod",
      "pinch",      "lateral",     "hook",         "palm_support"};
  ASSERT_EQ(AllGraspTypes().size(), expected.size());
  for (std::size_t i = 0; i < expected.size(); ++i) {
    EXPECT_EQ(GraspTypeName(AllGraspTypes()[i]), expected[i]);
    EXPECT_EQ(ParseGraspType(expected[i]), AllGraspTypes()[i]);
  }
  EXPECT_FALSE(ParseGraspType("power").has_value());
  EXPECT_FALSE(RequiresForceClosure(GraspType::kPalmSupport));
  EXPECT_TRUE(RequiresPalm(GraspType::kMediumWrap));
  EXPECT_FALSE(RequiresPalm(GraspType::kPinch));
  for (const GraspTypeOptions& g : DefaultGraspTypeOptions()) EXPECT_TRUE(g.Validate("x").ok());
  GraspTypeOptions bad;
  bad.max_thickness_m = -1.0;
  EXPECT_EQ(bad.Validate("hook").message().rfind("GraspTypeOptions(hook)::max_thickness_m", 0), 0u);
}

class GraspAcceptanceTest : public ::testing::Test {
 protected:
  RayDevice device_;
  const HandModel& model_ = HandModel::Default();
};

TEST_F(GraspAcceptanceTest, CylinderWrapHasPalmContactAndForceClosure) {
  const SynthObject cylinder = MakeObject(ObjectFamily::kCylinder, kSeed);
  const RayScene scene(device_, cylinder.mesh);
  const GraspPlanner planner(model_, {});
  const SurfaceSamples samples = SampleSurface(cylinder.mesh, 4 * kWrapAttempts, kSeed);
  int accepted = 0, tried = 0;
  for (Eigen::Index i = 0; i < samples.points.rows() && tried < kWrapAttempts; ++i) {
    const Vec3d n = samples.normals.row(i).cast<double>().transpose().normalized();
    if (std::abs(n.z()) > 0.1) continue;  // the side, not a cap
    ++tried;
    const auto grasp = planner.Plan(scene, device_, GraspType::kMediumWrap, {},
                                    samples.points.row(i).cast<double>().transpose(), n, kSeed + i);
    if (!grasp || !grasp->accepted) continue;
    ++accepted;
    EXPECT_TRUE(grasp->quality.palm_contact);
    EXPECT_TRUE(grasp->quality.force_closure);
    EXPECT_GE(grasp->quality.num_touching_segments, 4);
    EXPECT_LE(grasp->quality.hand_in_object_m, 0.001);
    EXPECT_LE(grasp->quality.self_penetration_m, 0.001);
    EXPECT_EQ(grasp->quality.num_dorsal_contact_vertices, 0);
  }
  EXPECT_GT(accepted, 0) << "no wrap of " << cylinder.id << " accepted in " << tried << " tries";
}

TEST_F(GraspAcceptanceTest, OneSidedClawIsRejected) {
  // Curled fingers lowered onto the top face of a box until a fingertip touches: every contact
  // lies on one face.
  const SynthObject box = MakeObject(ObjectFamily::kRoundedBox, kSeed);
  const RayScene scene(device_, box.mesh);
  const HandAnatomy anatomy(model_);
  HandParams hand;
  Articulation claw{};
  for (int d = 0; d < kThumb; ++d) claw[static_cast<std::size_t>(d)].flexion = {0.5, 0.9, 0.6};
  claw[kThumb].flexion = {-0.6, 0.0, 0.0};
  anatomy.SetArticulation(claw, hand);
  // The palm (-y) faces down (-z): a quarter turn about x.
  const Vec3d orient = 0.5 * 3.14159265358979323846 * Vec3d::UnitX();
  for (int a = 0; a < 3; ++a) hand.pose[static_cast<std::size_t>(a)] = orient[a];
  const float top = box.mesh.vertices.col(2).maxCoeff();
  hand.trans = {0.12, 0.0, top + 0.2};
  const Points3f vertices = model_.Pose(hand).vertices;
  float drop = 1e9f;
  for (Eigen::Index v = 0; v < vertices.rows(); ++v) {
    const auto hit = scene.FirstHit(vertices.row(v).transpose(), -Vec3f::UnitZ());
    if (hit) drop = std::min(drop, hit->t);
  }
  ASSERT_LT(drop, 1.0f) << "the claw is not above the box";
  hand.trans[2] -= drop - 0.0005;
  const GraspQuality q = EvaluateGrasp(anatomy, hand, scene, device_, GraspType::kLargeWrap, {});
  EXPECT_GT(q.num_touching_segments, 0);
  EXPECT_FALSE(q.force_closure);
  EXPECT_FALSE(Accepted(q, GraspType::kLargeWrap, {}));
  EXPECT_FALSE(Accepted(q, GraspType::kPinch, {}));
}

TEST(GraspPictures, TheFirstOfEachTypeTestSplitFirstWithALeftHandsContactsMirrored) {
  const std::filesystem::path dir = std::filesystem::path(::testing::TempDir()) / "grasp_pictures";
  std::filesystem::create_directories(dir / "objects");
  WriteMesh(dir / "objects" / "box.ply", MakeBox(Vec3f(0.03f, 0.03f, 0.03f)));
  const auto record = [](const std::string& sequence, GraspType type, Side side) {
    GraspRecord r;
    r.sequence = sequence;
    r.object_id = "box";
    r.type = type;
    r.hand_in_obj.side = side;
    r.quality.contacts.push_back({Vec3d(0.01, 0.02, 0.03), Vec3d::UnitX()});
    return r;
  };
  DatasetSummary summary;
  summary.grasps["train"] = {record("train_0", GraspType::kPinch, Side::kRight)};
  summary.grasps["test"] = {record("test_0", GraspType::kHook, Side::kRight),
                            record("test_1", GraspType::kPinch, Side::kLeft),
                            record("test_2", GraspType::kHook, Side::kRight),
                            record("test_3", GraspType::kHook, Side::kRight)};
  const std::vector<GraspPicture> pictures =
      SelectGraspPictures(summary, HandModel::Default(), dir, 2);
  std::vector<std::string> names;
  for (const GraspPicture& p : pictures) names.push_back(p.name);
  // Taxonomy order (pinch before hook), the test split before train, two of each at most.
  EXPECT_EQ(names, (std::vector<std::string>{"pinch_test_1", "pinch_train_0", "hook_test_0",
                                             "hook_test_2"}));
  ASSERT_EQ(pictures[0].contacts.rows(), 1);
  EXPECT_FLOAT_EQ(pictures[0].contacts(0, 0), -0.01f);  // left: mirrored back
  EXPECT_FLOAT_EQ(pictures[1].contacts(0, 0), 0.01f);
  EXPECT_EQ(pictures[0].caption, "pinch  test_1");
  EXPECT_GT(pictures[0].object.num_faces(), 0);
  EXPECT_EQ(pictures[0].hand.num_vertices(), HandModel::Default().num_vertices());
  EXPECT_THROW(SelectGraspPictures(summary, HandModel::Default(), dir / "nowhere", 1),
               std::runtime_error);
}

}  // namespace
}  // namespace toch::replay
