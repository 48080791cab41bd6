#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "toch/core/primitives.h"
#include "toch/core/raycast.h"
#include "toch/core/sampling.h"

namespace toch {
namespace {

constexpr uint64_t kSeed = 11;
constexpr int kTrials = 1000;
constexpr float kTolerance = 1e-5f;

TEST(PrimitivesTest, AreClosedOutwardAndOfTheRightVolume) {
  constexpr double kPi = 3.14159265358979;
  const Mesh sphere = MakeSphere(0.05f, 64, 128);
  const Mesh box = MakeBox(Vec3f(0.01f, 0.02f, 0.03f));
  const Mesh torus = MakeTorus(0.05f, 0.01f, 128, 64);
  for (const Mesh* m : {&sphere, &box, &torus}) EXPECT_TRUE(IsClosedAndOriented(*m));
  EXPECT_NEAR(SignedVolume(sphere), 4.0 / 3.0 * kPi * std::pow(0.05, 3), 1e-2 * 5.2e-4);
  EXPECT_NEAR(SignedVolume(box), 0.02 * 0.04 * 0.06, 1e-6 * 4.8e-5);
  EXPECT_NEAR(SignedVolume(torus), 2 * kPi * kPi * 0.05 * 0.01 * 0.01, 1e-2 * 9.9e-5);
  EXPECT_EQ(torus.num_faces(), 2 * 128 * 64);
}

TEST(SamplingTest, IsSeededOnTheSurfaceWithUnitNormals) {
  const Mesh sphere = MakeSphere(0.05f, 32, 64);
  const SurfaceSamples a = SampleSurface(sphere, 500, kSeed);
  const SurfaceSamples b = SampleSurface(sphere, 500, kSeed);
  const SurfaceSamples c = SampleSurface(sphere, 500, kSeed + 1);
  EXPECT_EQ(a.points, b.points);
  EXPECT_NE(a.points, c.points);
  for (int i = 0; i < a.size(); ++i) {
    EXPECT_NEAR(a.normals.row(i).norm(), 1.0f, kTolerance);
    EXPECT_LE(a.points.row(i).norm(), 0.05f + kTolerance);
    EXPECT_GT(a.points.row(i).dot(a.normals.row(i)), 0.0f);  // outward
  }
}

TEST(SamplingTest, AMirroredMeshGetsMirroredSamples) {
  const Mesh torus = MakeTorus(0.05f, 0.02f, 24, 12);
  Mesh mirrored = torus;
  mirrored.vertices.col(0) = -mirrored.vertices.col(0);
  mirrored.faces.col(1).swap(mirrored.faces.col(2));
  const SurfaceSamples a = SampleSurface(torus, 500, kSeed);
  const SurfaceSamples b = SampleSurface(mirrored, 500, kSeed);
  Points3f want_points = a.points, want_normals = a.normals;
  want_points.col(0) = -want_points.col(0);
  want_normals.col(0) = -want_normals.col(0);
  EXPECT_EQ(b.points, want_points);
  EXPECT_LE((b.normals - want_normals).cwiseAbs().maxCoeff(), kTolerance);
}

TEST(SamplingTest, IsUniformByArea) {
  // A box of 1 x 2 x 4: the share of the points on each pair of faces is its share of the area.
  const Mesh box = MakeBox(Vec3f(0.5f, 1.0f, 2.0f));
  constexpr int kN = 70000;
  const SurfaceSamples s = SampleSurface(box, kN, kSeed);
  std::array<int, 3> per_axis{};
  for (int i = 0; i < kN; ++i) {
    int axis;
    s.normals.row(i).cwiseAbs().maxCoeff(&axis);
    ++per_axis[axis];
  }
  // Face areas: x faces 2·8, y faces 2·4, z faces 2·2, of 28 in total.
  EXPECT_NEAR(per_axis[0] / double(kN), 16.0 / 28.0, 0.01);
  EXPECT_NEAR(per_axis[1] / double(kN), 8.0 / 28.0, 0.01);
  EXPECT_NEAR(per_axis[2] / double(kN), 4.0 / 28.0, 0.01);
}

TEST(RaySceneTest, FirstHitClosestAndContainsAgreeWithASphere) {
  RayDevice device;
  constexpr float kRadius = 0.05f;
  const Mesh sphere = MakeSphere(kRadius, 128, 256);
  const RayScene scene(device, sphere);
  const float sagitta = kRadius * (1.0f - std::cos(3.14159265f / 128));
  std::mt19937_64 rng(kSeed);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  for (int trial = 0; trial < kTrials; ++trial) {
    const Vec3f p = 0.1f * Vec3f(normal(rng), normal(rng), normal(rng));
    const bool inside = p.norm() < kRadius;
    if (std::abs(p.norm() - kRadius) > 2 * sagitta) {
      EXPECT_EQ(scene.Contains(p), inside) << p.transpose();
    }
    const auto closest = scene.Closest(p);
    ASSERT_TRUE(closest.has_value());
    EXPECT_NEAR(closest->distance, std::abs(p.norm() - kRadius), 2 * sagitta);
    const Vec3f on_face =
        (1 - closest->u - closest->v) * sphere.vertices.row(sphere.faces(closest->face, 0)) +
        closest->u * sphere.vertices.row(sphere.faces(closest->face, 1)) +
        closest->v * sphere.vertices.row(sphere.faces(closest->face, 2));
    EXPECT_LE((on_face - closest->point).norm(), kTolerance);
    // A ray from outside towards the centre hits at |p| − r, on a front face.
    if (!inside) {
      const Vec3f dir = -p.normalized();
      const auto hit = scene.FirstHit(p, dir);
      ASSERT_TRUE(hit.has_value());
      EXPECT_NEAR(hit->t, p.norm() - kRadius, 2 * sagitta);
      EXPECT_LT(hit->normal.dot(dir), 0.0f);
    }
  }
  EXPECT_FALSE(scene.Closest(Vec3f(1, 0, 0), 0.5f).has_value());
}

TEST(RaySceneTest, AQueryFarBeyondAnySceneIsAnsweredWithoutEmbree) {
  // Embree aborts the process on a ray or query beyond about 1.8e18; these must come back empty.
  RayDevice device;
  const RayScene scene(device, MakeSphere(0.04f, 16, 32));
  const Vec3f toward(1, 0, 0);
  for (const Vec3f& far : {Vec3f(-1e20f, 0, 0), Vec3f(0, 1e38f, 0), Vec3f(0, 0, -2e12f),
                           Vec3f(std::numeric_limits<float>::infinity(), 0, 0),
                           Vec3f(0, std::numeric_limits<float>::quiet_NaN(), 0)}) {
    EXPECT_FALSE(scene.FirstHit(far, toward).has_value()) << far.transpose();
    EXPECT_FALSE(scene.Contains(far)) << far.transpose();
    EXPECT_FALSE(scene.Closest(far).has_value()) << far.transpose();
  }
  EXPECT_FALSE(scene.FirstHit(Vec3f(-1, 0, 0), Vec3f(std::nanf(""), 0, 0)).has_value());
  // Within the range, queries are answered as before, however far.
  EXPECT_TRUE(scene.FirstHit(Vec3f(-1e6f, 0, 0), toward).has_value());
  EXPECT_TRUE(scene.Closest(Vec3f(0, 0, 1e6f)).has_value());
  EXPECT_TRUE(scene.Contains(Vec3f(0, 0, 0)));
}

TEST(RaySceneTest, BoundsAreTheMeshsBoundingBox) {
  RayDevice device;
  Mesh box = MakeBox(Vec3f(0.5f, 1.0f, 2.0f));
  box.vertices.rowwise() += Eigen::RowVector3f(1.0f, -2.0f, 3.0f);
  const RayScene scene(device, box);
  EXPECT_TRUE(scene.bounds().min().isApprox(Vec3f(0.5f, -3.0f, 1.0f)));
  EXPECT_TRUE(scene.bounds().max().isApprox(Vec3f(1.5f, -1.0f, 5.0f)));
}

TEST(RaySceneTest, DeformableSceneFollowsNewVertices) {
  RayDevice device;
  const Mesh box = MakeBox(Vec3f(0.01f, 0.01f, 0.01f));
  RayScene scene(device, box, RayScene::Motion::kDeformable);
  const Vec3f origin(0, 0, 0.1f), down(0, 0, -1);
  ASSERT_NEAR(scene.FirstHit(origin, down)->t, 0.09f, kTolerance);
  Points3f moved = box.vertices;
  moved.col(2).array() += 0.05f;
  scene.UpdateVertices(moved);
  EXPECT_NEAR(scene.FirstHit(origin, down)->t, 0.04f, kTolerance);
  EXPECT_TRUE(scene.bounds().min().isApprox(Vec3f(-0.01f, -0.01f, 0.04f)));
  EXPECT_TRUE(scene.bounds().max().isApprox(Vec3f(0.01f, 0.01f, 0.06f)));
  EXPECT_THROW(scene.UpdateVertices(Points3f::Zero(3, 3)), std::invalid_argument);
  RayScene fixed(device, box);
  EXPECT_THROW(fixed.UpdateVertices(moved), std::logic_error);
}

}  // namespace
}  // namespace toch
