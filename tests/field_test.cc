#include "toch/core/field.h"

#include <gtest/gtest.h>

#include <random>

#include "toch/core/hand_model.h"
#include "toch/core/primitives.h"
#include "toch/core/sampling.h"

namespace toch {
namespace {

constexpr uint64_t kSeed = 7;
constexpr int kNumPoints = 2000;
constexpr int kRigidTrials = 20;
constexpr float kInvarianceTolerance = 1e-6f;  // metres: invariant up to float rounding
constexpr float kFloatTolerance = 1e-6f;       // metres, for exact geometric cases
constexpr double kTranslationScale = 0.5;      // metres, a room-sized scene

Mesh Translated(Mesh mesh, const Vec3f& t) {
  mesh.vertices.rowwise() += t.transpose();
  return mesh;
}

/// The field of a hand mesh that is its own canonical template.
TochField FieldOf(const RayDevice& device, const Mesh& object, const Mesh& hand,
                  const Points3f& points, const Points3f& normals, FieldOptions options = {}) {
  FieldComputer computer(device, object, hand.faces, hand.vertices, options);
  return computer.Compute(points, normals, hand.vertices);
}

TEST(FieldTest, PlaneCaseGivesTheGapAlongTheNormal) {
  RayDevice device;
  // The object's top face is at z = 0.01; the hand box's bottom face at z = 0.035.
  const Mesh object = MakeBox(Vec3f(0.05f, 0.05f, 0.01f));
  const Mesh hand = Translated(MakeBox(Vec3f(0.02f, 0.02f, 0.01f)), Vec3f(0, 0, 0.045f));
  Points3f points(3, 3), normals(3, 3);
  points << 0, 0, 0.01f, 0.015f, -0.01f, 0.01f, 0.04f, 0.04f, 0.01f;  // The last misses the hand.
  normals.rowwise() = Eigen::RowVector3f(0, 0, 1);
  const TochField field = FieldOf(device, object, hand, points, normals);
  EXPECT_EQ(field.c, (std::vector<uint8_t>{1, 1, 0}));
  EXPECT_NEAR(field.d(0), 0.025f, kFloatTolerance);
  EXPECT_NEAR(field.d(1), 0.025f, kFloatTolerance);
  EXPECT_EQ(field.d(2), 0.0f);
  // The hand is its own template: y is the hit point itself.
  EXPECT_LE((field.y.row(1) - Eigen::RowVector3f(0.015f, -0.01f, 0.035f)).norm(), kFloatTolerance);
}

TEST(FieldTest, CutOffDropsFarCorrespondences) {
  RayDevice device;
  const Mesh object = MakeBox(Vec3f(0.05f, 0.05f, 0.01f));
  const Mesh hand = Translated(MakeBox(Vec3f(0.02f, 0.02f, 0.01f)), Vec3f(0, 0, 0.08f));
  Points3f points(1, 3), normals(1, 3);
  points << 0, 0, 0.01f;
  normals << 0, 0, 1;
  FieldOptions near;
  near.max_distance = 0.05;
  EXPECT_EQ(FieldOf(device, object, hand, points, normals).c[0], 1);  // 0.06 m <= 0.10 m
  EXPECT_EQ(FieldOf(device, object, hand, points, normals, near).c[0], 0);
}

TEST(FieldTest, SphereToSphereDistanceMatchesTheGap) {
  RayDevice device;
  constexpr float kObjectRadius = 0.04f, kHandRadius = 0.03f, kCentreDistance = 0.1f;
  constexpr int kRings = 96, kSegments = 192;
  const Mesh object = MakeSphere(kObjectRadius, kRings, kSegments);
  const Mesh hand =
      Translated(MakeSphere(kHandRadius, kRings, kSegments), Vec3f(kCentreDistance, 0, 0));
  // Points on the exact sphere facing the hand, within a small cone about +x.
  std::mt19937_64 rng(kSeed);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  constexpr int kN = 200;
  Points3f points(kN, 3), normals(kN, 3);
  for (int i = 0; i < kN; ++i) {
    const Vec3f n = Vec3f(1.0f, 0.1f * normal(rng), 0.1f * normal(rng)).normalized();
    normals.row(i) = n.transpose();
    points.row(i) = kObjectRadius * n.transpose();
  }
  const TochField field = FieldOf(device, object, hand, points, normals);
  // Analytic ray/sphere distance; tessellation moves the surface by at most the sagitta.
  const float sagitta = kHandRadius * (1.0f - std::cos(3.14159265f / kRings));
  for (int i = 0; i < kN; ++i) {
    const Vec3f o = points.row(i), n = normals.row(i);
    const Vec3f oc = o - Vec3f(kCentreDistance, 0, 0);
    const float b = oc.dot(n), disc = b * b - (oc.squaredNorm() - kHandRadius * kHandRadius);
    ASSERT_GT(disc, 0.0f);
    ASSERT_EQ(field.c[i], 1) << i;
    EXPECT_NEAR(field.d(i), -b - std::sqrt(disc), 2.0f * sagitta) << i;
  }
}

TEST(FieldTest, PointsInsideTheHandHaveNegativeDistance) {
  RayDevice device;
  const Mesh object = MakeSphere(0.05f, 32, 64);
  // The hand sphere overlaps the object: object points near +x lie inside it.
  const Mesh hand = Translated(MakeSphere(0.03f, 32, 64), Vec3f(0.06f, 0, 0));
  const SurfaceSamples samples = SampleSurface(object, kNumPoints, kSeed);
  const TochField field = FieldOf(device, object, hand, samples.points, samples.normals);
  const RayScene hand_scene(device, hand);
  int inside = 0;
  for (int i = 0; i < samples.size(); ++i) {
    if (!hand_scene.Contains(samples.points.row(i).transpose())) continue;
    ++inside;
    ASSERT_EQ(field.c[i], 1) << i;
    EXPECT_LT(field.d(i), 0.0f) << i;
  }
  EXPECT_GT(inside, 0);
  for (int i = 0; i < samples.size(); ++i) {
    if (field.c[i] && field.d(i) < 0.0f) {
      EXPECT_TRUE(hand_scene.Contains(samples.points.row(i).transpose())) << i;
    }
  }
}

/// A U opening upwards: a floor and two walls, as one mesh of three boxes.
Mesh MakeU() {
  Mesh u;
  const Mesh parts[3] = {MakeBox(Vec3f(0.05f, 0.02f, 0.005f)),
                         Translated(MakeBox(Vec3f(0.005f, 0.02f, 0.03f)), Vec3f(-0.045f, 0, 0.03f)),
                         Translated(MakeBox(Vec3f(0.005f, 0.02f, 0.03f)), Vec3f(0.045f, 0, 0.03f))};
  u.vertices.resize(24, 3);
  u.faces.resize(36, 3);
  for (int i = 0; i < 3; ++i) {
    u.vertices.middleRows(8 * i, 8) = parts[i].vertices;
    u.faces.middleRows(12 * i, 12) = parts[i].faces.array() + 8 * i;
  }
  return u;
}

TEST(FieldTest, ConcavityCheckDropsPointsWhoseRayMeetsTheObjectFirst) {
  RayDevice device;
  const Mesh object = MakeU();
  // The hand sits outside the right wall, at the height of the walls.
  const Mesh hand = Translated(MakeBox(Vec3f(0.01f, 0.01f, 0.01f)), Vec3f(0.08f, 0, 0.03f));
  Points3f points(2, 3), normals(2, 3);
  points << -0.04f, 0, 0.03f,  // inner face of the left wall, facing +x through the right wall
      0.05f, 0, 0.03f;         // outer face of the right wall, facing +x straight at the hand
  normals.rowwise() = Eigen::RowVector3f(1, 0, 0);
  const TochField field = FieldOf(device, object, hand, points, normals);
  EXPECT_EQ(field.c[0], 0);
  EXPECT_EQ(field.c[1], 1);
  EXPECT_NEAR(field.d(1), 0.02f, kFloatTolerance);
}

TEST(FieldTest, ComputersShareAPreparedObjectSceneAndAgreeWithAnOwnOne) {
  RayDevice device;
  const Mesh object = MakeU();
  const Mesh hand = Translated(MakeBox(Vec3f(0.01f, 0.01f, 0.01f)), Vec3f(0.08f, 0, 0.03f));
  Points3f points(2, 3), normals(2, 3);
  points << -0.04f, 0, 0.03f, 0.05f, 0, 0.03f;
  normals.rowwise() = Eigen::RowVector3f(1, 0, 0);
  const auto scene = std::make_shared<const RayScene>(device, object);
  FieldComputer first(device, scene, hand.faces, hand.vertices);
  FieldComputer second(device, scene, hand.faces, hand.vertices);
  EXPECT_EQ(&first.object_scene(), scene.get());
  EXPECT_EQ(&second.object_scene(), scene.get());
  const TochField own = FieldOf(device, object, hand, points, normals);
  for (FieldComputer* computer : {&first, &second}) {
    const TochField shared = computer->Compute(points, normals, hand.vertices);
    EXPECT_EQ(shared.c, own.c);
    EXPECT_EQ(shared.d, own.d);
    EXPECT_EQ(shared.y, own.y);
  }
  EXPECT_THROW(FieldComputer(device, std::shared_ptr<const RayScene>(), hand.faces, hand.vertices),
               std::invalid_argument);
}

Mesh Transformed(Mesh mesh, const Eigen::Isometry3d& T) {
  for (Eigen::Index v = 0; v < mesh.vertices.rows(); ++v) {
    mesh.vertices.row(v) = (T * mesh.vertices.row(v).cast<double>().transpose()).cast<float>();
  }
  return mesh;
}

TEST(FieldTest, InvariantToAJointRigidMotion) {
  RayDevice device;
  const HandModel& model = HandModel::Default();
  HandParams params;
  params.pose[3 * 2 + 2] = 0.6;  // Bend the index finger a little.
  params.trans = {0.0, 0.05, 0.0};
  const Mesh hand = model.PosedMesh(params);
  const Mesh object = MakeSphere(0.04f, 48, 96);
  const SurfaceSamples samples = SampleSurface(object, kNumPoints, kSeed);
  const Points3f canonical = model.data().v_template;

  FieldComputer reference(device, object, hand.faces, canonical);
  const TochField base = reference.Compute(samples.points, samples.normals, hand.vertices);
  ASSERT_GT(base.num_correspondences(), 0);

  std::mt19937_64 rng(kSeed);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (int trial = 0; trial < kRigidTrials; ++trial) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::Quaterniond(normal(rng), normal(rng), normal(rng), normal(rng))
                     .normalized()
                     .toRotationMatrix();
    T.translation() = kTranslationScale * Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
    Points3f points = samples.points, normals = samples.normals;
    for (int i = 0; i < samples.size(); ++i) {
      points.row(i) = (T * samples.points.row(i).cast<double>().transpose()).cast<float>();
      normals.row(i) =
          (T.linear() * samples.normals.row(i).cast<double>().transpose()).cast<float>();
    }
    FieldComputer moved(device, Transformed(object, T), hand.faces, canonical);
    const TochField field = moved.Compute(points, normals, Transformed(hand, T).vertices);
    ASSERT_EQ(field.c, base.c) << "trial " << trial;
    EXPECT_LE((field.d - base.d).cwiseAbs().maxCoeff(), kInvarianceTolerance) << "trial " << trial;
    EXPECT_LE((field.y - base.y).cwiseAbs().maxCoeff(), kInvarianceTolerance) << "trial " << trial;
  }
}

TEST(FieldTest, OptionsAreValidated) {
  FieldOptions options;
  EXPECT_TRUE(options.Validate().ok());
  options.max_distance = -1.0;
  const Status s = options.Validate();
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("FieldOptions::max_distance"), std::string::npos) << s.message();
}

}  // namespace
}  // namespace toch
