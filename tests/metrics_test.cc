#include "toch/core/metrics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <random>
#include <stdexcept>
#include <utility>
#include <vector>

#include "toch/core/hand_model.h"
#include "toch/core/hand_params.h"
#include "toch/core/status.h"

namespace toch {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kMmPerM = 1000.0;
constexpr double kCm3PerM3 = 1e6;
constexpr uint32_t kSeed = 20240517;
constexpr int kNumTrials = 1000;

/// Tolerance on errors computed in double from double inputs of decimetre scale, mm.
constexpr double kDoubleToleranceMm = 1e-8;
/// Tolerance on errors computed from `float` positions of decimetre scale (ε·0.1 m ≈ 1e-5 mm), mm.
constexpr double kFloatToleranceMm = 1e-3;

using Keypoints = Eigen::Matrix<double, kNumKeypoints, 3, Eigen::RowMajor>;

Points3d RandomPoints(std::mt19937& rng, int n, double half_extent_m) {
  std::uniform_real_distribution<double> coordinate(-half_extent_m, half_extent_m);
  Points3d points(n, 3);
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < 3; ++k) points(i, k) = coordinate(rng);
  }
  return points;
}

Vec3d RandomUnitVector(std::mt19937& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  const Vec3d v(normal(rng), normal(rng), normal(rng));
  return v.normalized();
}

/// A rotation drawn uniformly from SO(3): a normalised 4-d Gaussian is a uniform unit quaternion.
Eigen::Matrix3d RandomRotation(std::mt19937& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::Quaterniond q(normal(rng), normal(rng), normal(rng), normal(rng));
  return q.normalized().toRotationMatrix();
}

Similarity3d RandomSimilarity(std::mt19937& rng) {
  std::uniform_real_distribution<double> log_scale(std::log(0.5), std::log(2.0));
  std::uniform_real_distribution<double> offset(-1.0, 1.0);
  Similarity3d transform;
  transform.scale = std::exp(log_scale(rng));
  transform.rotation = RandomRotation(rng);
  transform.translation = Vec3d(offset(rng), offset(rng), offset(rng));
  return transform;
}

Points3d Apply(const Similarity3d& transform, const Points3d& points) {
  Points3d out(points.rows(), 3);
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    out.row(i) = (transform * Vec3d(points.row(i).transpose())).transpose();
  }
  return out;
}

// --- Test meshes -----------------------------------------------------------------------------

/// Reverses the triangles of a convex mesh that face `inside` (a point inside it), so that every
/// triangle is counter-clockwise seen from outside.
void OrientOutward(Mesh& mesh, const Vec3f& inside) {
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const Vec3f a = mesh.vertices.row(mesh.faces(f, 0));
    const Vec3f b = mesh.vertices.row(mesh.faces(f, 1));
    const Vec3f c = mesh.vertices.row(mesh.faces(f, 2));
    if ((b - a).cross(c - a).dot(a - inside) < 0.0f) std::swap(mesh.faces(f, 1), mesh.faces(f, 2));
  }
}

/// The axis-aligned box `[lo, hi]`: 8 vertices, 12 triangles.
Mesh MakeTestBox(const Vec3f& lo, const Vec3f& hi) {
  Mesh mesh;
  mesh.vertices.resize(8, 3);
  for (int corner = 0; corner < 8; ++corner) {
    mesh.vertices.row(corner) << (corner & 1 ? hi.x() : lo.x()), (corner & 2 ? hi.y() : lo.y()),
        (corner & 4 ? hi.z() : lo.z());
  }
  // The six faces as quads of corner indices (bit 0: x, bit 1: y, bit 2: z).
  constexpr int kQuads[6][4] = {{0, 2, 6, 4}, {1, 3, 7, 5}, {0, 1, 5, 4},
                                {2, 3, 7, 6}, {0, 1, 3, 2}, {4, 5, 7, 6}};
  mesh.faces.resize(12, 3);
  for (int q = 0; q < 6; ++q) {
    mesh.faces.row(2 * q) << kQuads[q][0], kQuads[q][1], kQuads[q][2];
    mesh.faces.row(2 * q + 1) << kQuads[q][0], kQuads[q][2], kQuads[q][3];
  }
  OrientOutward(mesh, (lo + hi) / 2.0f);
  return mesh;
}

/// An icosphere: the icosahedron with each triangle split into four `subdivisions` times, its
/// vertices pushed onto the sphere. One vertex sits at the south pole `centre − radius·z`.
Mesh MakeTestIcosphere(const Vec3d& centre, double radius, int subdivisions) {
  const double phi = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<Vec3d> v = {{-1, phi, 0}, {1, phi, 0}, {-1, -phi, 0}, {1, -phi, 0},
                          {0, -1, phi}, {0, 1, phi}, {0, -1, -phi}, {0, 1, -phi},
                          {phi, 0, -1}, {phi, 0, 1}, {-phi, 0, -1}, {-phi, 0, 1}};
  std::vector<Eigen::Vector3i> f = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                    {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                    {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                    {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  for (Vec3d& p : v) p.normalize();
  for (int level = 0; level < subdivisions; ++level) {
    std::map<std::pair<int, int>, int> midpoints;
    auto midpoint = [&](int i, int j) {
      const auto key = std::minmax(i, j);
      const auto found = midpoints.find(key);
      if (found != midpoints.end()) return found->second;
      v.push_back((v[i] + v[j]).normalized());
      const int index = static_cast<int>(v.size()) - 1;
      midpoints.emplace(key, index);
      return index;
    };
    std::vector<Eigen::Vector3i> finer;
    for (const Eigen::Vector3i& t : f) {
      const int ab = midpoint(t[0], t[1]), bc = midpoint(t[1], t[2]), ca = midpoint(t[2], t[0]);
      finer.insert(finer.end(), {{t[0], ab, ca}, {t[1], bc, ab}, {t[2], ca, bc}, {ab, bc, ca}});
    }
    f = std::move(finer);
  }
  // Rotate vertex 6, (0, −1, −φ), onto the south pole −z, about their common normal.
  const Vec3d from = Vec3d(0, -1, -phi).normalized(), to = -Vec3d::UnitZ();
  const Eigen::Matrix3d to_pole =
      Eigen::AngleAxisd(std::acos(from.dot(to)), from.cross(to).normalized()).toRotationMatrix();
  Mesh mesh;
  mesh.vertices.resize(static_cast<Eigen::Index>(v.size()), 3);
  for (size_t i = 0; i < v.size(); ++i) {
    mesh.vertices.row(static_cast<Eigen::Index>(i)) =
        (centre + radius * (to_pole * v[i])).cast<float>().transpose();
  }
  mesh.faces.resize(static_cast<Eigen::Index>(f.size()), 3);
  for (size_t i = 0; i < f.size(); ++i) mesh.faces.row(static_cast<Eigen::Index>(i)) = f[i];
  OrientOutward(mesh, centre.cast<float>());
  return mesh;
}

/// The enclosed volume of a closed, outward-oriented mesh by the divergence theorem,
/// `Σ_f a·(b × c) / 6`, cubic metres.
double MeshVolumeM3(const Mesh& mesh) {
  double volume = 0.0;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const Vec3d a = mesh.vertices.row(mesh.faces(f, 0)).cast<double>();
    const Vec3d b = mesh.vertices.row(mesh.faces(f, 1)).cast<double>();
    const Vec3d c = mesh.vertices.row(mesh.faces(f, 2)).cast<double>();
    volume += a.dot(b.cross(c)) / 6.0;
  }
  return volume;
}

class MetricsMeshTest : public ::testing::Test {
 protected:
  RayScene Scene(const Mesh& mesh) const { return RayScene(device_, mesh); }

  RayDevice device_;
};

// --- MPJPE, PA-MPJPE, MPVPE ------------------------------------------------------------------

TEST(MpjpeTest, KnownOffsetGivesItsLength) {
  std::mt19937 rng(kSeed);
  const Vec3d offset_m(0.003, 0.004, 0.0);  // 5 mm.
  constexpr double kOffsetMm = 5.0;
  for (int trial = 0; trial < kNumTrials; ++trial) {
    const Keypoints gt = RandomPoints(rng, kNumKeypoints, 0.1);
    const Keypoints pred = gt.rowwise() + offset_m.transpose();
    ASSERT_NEAR(MpjpeMm(pred, gt), kOffsetMm, kDoubleToleranceMm) << "trial " << trial;
  }
}

TEST(MpjpeTest, IsTheMeanOfPerJointDistances) {
  Points3d gt = Points3d::Zero(4, 3);
  Points3d pred = gt;
  pred(0, 0) = 0.001;  // 1 mm.
  pred(1, 1) = 0.003;  // 3 mm.
  EXPECT_NEAR(MpjpeMm(pred, gt), (1.0 + 3.0) / 4.0, kDoubleToleranceMm);
}

TEST(MpjpeTest, RejectsMismatchedOrEmptyInput) {
  EXPECT_THROW(MpjpeMm(Points3d::Zero(3, 3), Points3d::Zero(4, 3)), std::invalid_argument);
  EXPECT_THROW(MpjpeMm(Points3d(0, 3), Points3d(0, 3)), std::invalid_argument);
}

TEST(PaMpjpeTest, InvariantToASimilarityOfThePrediction) {
  std::mt19937 rng(kSeed);
  for (int trial = 0; trial < kNumTrials; ++trial) {
    const Keypoints gt = RandomPoints(rng, kNumKeypoints, 0.1);
    const Keypoints pred = gt + RandomPoints(rng, kNumKeypoints, 0.01);
    const Keypoints moved = Apply(RandomSimilarity(rng), pred);
    ASSERT_NEAR(PaMpjpeMm(moved, gt), PaMpjpeMm(pred, gt), kDoubleToleranceMm) << "trial " << trial;
  }
}

TEST(PaMpjpeTest, RecoversAnExactSimilarity) {
  constexpr double kParameterTolerance = 1e-9;
  std::mt19937 rng(kSeed);
  for (int trial = 0; trial < kNumTrials; ++trial) {
    const Points3d pred = RandomPoints(rng, kNumKeypoints, 0.1);
    const Similarity3d gt_S_pred = RandomSimilarity(rng);
    const Points3d gt = Apply(gt_S_pred, pred);
    const Similarity3d estimate = AlignSimilarity(pred, gt);
    ASSERT_NEAR(estimate.scale, gt_S_pred.scale, kParameterTolerance) << "trial " << trial;
    ASSERT_TRUE(estimate.rotation.isApprox(gt_S_pred.rotation, kParameterTolerance));
    ASSERT_TRUE(estimate.translation.isApprox(gt_S_pred.translation, kParameterTolerance));
    ASSERT_NEAR(PaMpjpeMm(pred, gt), 0.0, kDoubleToleranceMm) << "trial " << trial;
  }
}

TEST(PaMpjpeTest, DoesNotAlignAMirrorImage) {
  std::mt19937 rng(kSeed);
  for (int trial = 0; trial < kNumTrials; ++trial) {
    const Points3d gt = RandomPoints(rng, kNumKeypoints, 0.1);
    Points3d mirrored = gt;
    mirrored.col(0) *= -1.0;
    const Similarity3d estimate = AlignSimilarity(mirrored, gt);
    ASSERT_NEAR(estimate.rotation.determinant(), 1.0, 1e-12) << "trial " << trial;
    ASSERT_TRUE((estimate.rotation.transpose() * estimate.rotation)
                    .isApprox(Eigen::Matrix3d::Identity(), 1e-12));
    ASSERT_GT(PaMpjpeMm(mirrored, gt), 1.0) << "trial " << trial;
  }
}

TEST(PaMpjpeTest, CollapsesACoincidentPredictionOntoTheCentroid) {
  const Points3d gt = (Points3d(2, 3) << 0.0, 0.0, 0.0, 0.002, 0.0, 0.0).finished();
  const Points3d pred = Points3d::Constant(2, 3, 0.5);
  const Similarity3d estimate = AlignSimilarity(pred, gt);
  EXPECT_EQ(estimate.scale, 0.0);
  EXPECT_NEAR(PaMpjpeMm(pred, gt), 1.0, kDoubleToleranceMm);
}

TEST(MpvpeTest, RandomOffsetsOfKnownLength) {
  constexpr int kNumVertices = 1000;
  constexpr double kOffsetM = 0.002;
  std::mt19937 rng(kSeed);
  const Points3f gt = RandomPoints(rng, kNumVertices, 0.1).cast<float>();
  Points3f pred = gt;
  for (int i = 0; i < kNumVertices; ++i) {
    pred.row(i) += (kOffsetM * RandomUnitVector(rng)).cast<float>().transpose();
  }
  EXPECT_NEAR(MpvpeMm(pred, gt), kOffsetM * kMmPerM, kFloatToleranceMm);
  EXPECT_NEAR(MpvpeMm(gt, gt), 0.0, kFloatToleranceMm);
  EXPECT_THROW(MpvpeMm(gt, gt.topRows(10)), std::invalid_argument);
}

TEST(MpvpeTest, ProcrustesVariantIgnoresASimilarity) {
  std::mt19937 rng(kSeed);
  const Points3d gt = RandomPoints(rng, 500, 0.1);
  const Points3f moved = Apply(RandomSimilarity(rng), gt).cast<float>();
  EXPECT_NEAR(PaMpvpeMm(moved, gt.cast<float>()), 0.0, kFloatToleranceMm);
  EXPECT_GT(MpvpeMm(moved, gt.cast<float>()), 1.0);
}

// --- Intersection volume ---------------------------------------------------------------------

/// The largest error of counting voxel centres of pitch `h` inside an axis-aligned box of extents
/// `L`: along each axis the count of centres is within one of `L_k / h`, so the volume is within
/// `Π(L_k + h) − Π L_k`.
double BoxVoxelBoundCm3(const Vec3d& extents_m, double h) {
  return ((extents_m.array() + h).prod() - extents_m.prod()) * kCm3PerM3;
}

TEST_F(MetricsMeshTest, OverlappingCubesGiveTheOverlapVolume) {
  // Two 4 cm cubes overlapping by 1 cm along x: 1 x 4 x 4 cm = 16 cm³.
  const RayScene a = Scene(MakeTestBox(Vec3f(0, 0, 0), Vec3f(0.04f, 0.04f, 0.04f)));
  const RayScene b = Scene(MakeTestBox(Vec3f(0.03f, 0, 0), Vec3f(0.07f, 0.04f, 0.04f)));
  constexpr double kOverlapCm3 = 16.0;
  const IntersectionVolumeOptions options;
  const double bound = BoxVoxelBoundCm3(Vec3d(0.01, 0.04, 0.04), options.voxel_size_m);
  EXPECT_NEAR(IntersectionVolumeCm3(a, b, options), kOverlapCm3, bound);
  // Here every face of the overlap lies on a voxel boundary, so the count is exact.
  constexpr double kAlignedToleranceCm3 = 1e-9;
  EXPECT_NEAR(IntersectionVolumeCm3(a, b, options), kOverlapCm3, kAlignedToleranceCm3);
  EXPECT_EQ(IntersectionVolumeCm3(a, b, options), IntersectionVolumeCm3(b, a, options));
}

TEST_F(MetricsMeshTest, RandomOverlappingBoxesWithinTheVoxelBound) {
  constexpr int kNumBoxTrials = 50;
  std::mt19937 rng(kSeed);
  std::uniform_real_distribution<float> size(0.01f, 0.04f), offset(-0.02f, 0.02f);
  IntersectionVolumeOptions options;
  options.voxel_size_m = 0.0007;
  for (int trial = 0; trial < kNumBoxTrials; ++trial) {
    const Vec3f lo_a(offset(rng), offset(rng), offset(rng));
    const Vec3f hi_a = lo_a + Vec3f(size(rng), size(rng), size(rng));
    const Vec3f lo_b(offset(rng), offset(rng), offset(rng));
    const Vec3f hi_b = lo_b + Vec3f(size(rng), size(rng), size(rng));
    const Vec3d extents = (hi_a.cwiseMin(hi_b) - lo_a.cwiseMax(lo_b)).cast<double>().cwiseMax(0.0);
    const double expected_cm3 = extents.prod() * kCm3PerM3;
    const double bound = BoxVoxelBoundCm3(extents, options.voxel_size_m);
    const double iv = IntersectionVolumeCm3(Scene(MakeTestBox(lo_a, hi_a)),
                                            Scene(MakeTestBox(lo_b, hi_b)), options);
    ASSERT_NEAR(iv, expected_cm3, bound) << "trial " << trial;
  }
}

TEST_F(MetricsMeshTest, SphereInsideABoxGivesTheSphereVolume) {
  constexpr double kRadiusM = 0.02;
  // The voxel count matches the icosphere's own volume within the voxel error, which at 1 mm for
  // a 2 cm sphere is well under 1 % (measured 0.13 %); the icosphere is within 1 % of the sphere
  // (measured 0.86 %), so the count is within 2 % of the sphere (measured 1.0 %).
  constexpr double kVoxelRelativeTolerance = 0.01;
  constexpr double kSphereRelativeTolerance = 0.02;
  const Mesh sphere = MakeTestIcosphere(Vec3d(0.01, 0.0, 0.0), kRadiusM, 3);
  const RayScene box = Scene(MakeTestBox(Vec3f(-0.05f, -0.05f, -0.05f), Vec3f(0.1f, 0.1f, 0.1f)));
  const double iv = IntersectionVolumeCm3(box, Scene(sphere));
  const double mesh_cm3 = MeshVolumeM3(sphere) * kCm3PerM3;
  const double sphere_cm3 = 4.0 / 3.0 * kPi * std::pow(kRadiusM, 3) * kCm3PerM3;
  EXPECT_NEAR(iv, mesh_cm3, kVoxelRelativeTolerance * mesh_cm3);
  EXPECT_NEAR(iv, sphere_cm3, kSphereRelativeTolerance * sphere_cm3);
}

/// The reference definition of IV, one `Contains` pair per voxel centre over the same grid.
double BruteForceIntersectionVolumeCm3(const RayScene& a, const RayScene& b, double h) {
  const Points3d va = a.mesh().vertices.cast<double>(), vb = b.mesh().vertices.cast<double>();
  const Vec3d lo = va.colwise().minCoeff().cwiseMax(vb.colwise().minCoeff()).transpose();
  const Vec3d hi = va.colwise().maxCoeff().cwiseMin(vb.colwise().maxCoeff()).transpose();
  const Eigen::Array3i cells = ((hi - lo) / h).array().ceil().cast<int>();
  int64_t count = 0;
  for (int k = 0; k < cells.z(); ++k) {
    for (int j = 0; j < cells.y(); ++j) {
      for (int i = 0; i < cells.x(); ++i) {
        const Vec3f p = (lo + h * Vec3d(i + 0.5, j + 0.5, k + 0.5)).cast<float>();
        count += a.Contains(p) && b.Contains(p);
      }
    }
  }
  return static_cast<double>(count) * h * h * h * kCm3PerM3;
}

TEST_F(MetricsMeshTest, MatchesTheVoxelByVoxelDefinitionOnAConcaveHand) {
  // Rows through the fingers cross the hand's surface many times.
  const Mesh hand_mesh = HandModel::Default().Template();
  const RayScene hand = Scene(hand_mesh);
  const Vec3f lo = hand_mesh.vertices.colwise().minCoeff().transpose();
  const Vec3f hi = hand_mesh.vertices.colwise().maxCoeff().transpose();
  const Vec3f mid = (lo + hi) / 2.0f;
  IntersectionVolumeOptions options;
  options.voxel_size_m = 0.002;
  for (const Vec3f& cut : {Vec3f(mid.x(), hi.y(), hi.z()), Vec3f(hi.x(), mid.y(), hi.z()),
                           Vec3f(hi.x(), hi.y(), mid.z())}) {
    const RayScene box = Scene(MakeTestBox(lo - Vec3f::Constant(0.01f), cut));
    EXPECT_EQ(IntersectionVolumeCm3(box, hand, options),
              BruteForceIntersectionVolumeCm3(box, hand, options.voxel_size_m));
  }
  // The whole hand: its enclosed volume, within the voxel error (measured 0.004 % at 1 mm).
  constexpr double kHandRelativeTolerance = 0.005;
  const RayScene around =
      Scene(MakeTestBox(lo - Vec3f::Constant(0.01f), hi + Vec3f::Constant(0.01f)));
  const double hand_cm3 = MeshVolumeM3(hand_mesh) * kCm3PerM3;
  EXPECT_NEAR(IntersectionVolumeCm3(around, hand), hand_cm3, kHandRelativeTolerance * hand_cm3);
}

TEST_F(MetricsMeshTest, DisjointMeshesHaveNoIntersection) {
  const RayScene a = Scene(MakeTestBox(Vec3f(0, 0, 0), Vec3f(0.04f, 0.04f, 0.04f)));
  const RayScene far = Scene(MakeTestBox(Vec3f(0.05f, 0, 0), Vec3f(0.09f, 0.04f, 0.04f)));
  EXPECT_EQ(IntersectionVolumeCm3(a, far), 0.0);
  // Spheres whose bounding boxes overlap at a corner while the spheres stay apart.
  const RayScene s1 = Scene(MakeTestIcosphere(Vec3d(0, 0, 0), 0.02, 3));
  const RayScene s2 = Scene(MakeTestIcosphere(Vec3d(0.035, 0.035, 0.035), 0.02, 3));
  EXPECT_EQ(IntersectionVolumeCm3(s1, s2), 0.0);
}

TEST(ViolatedConstraintTest, PrintsTheValueAsOperatorShiftDoes) {
  EXPECT_EQ(ViolatedConstraint("A::x", 1.5, "x < 1").message(),
            "A::x = 1.5. Violated constraint: x < 1");
  EXPECT_EQ(ViolatedConstraint("A::x", 0.0, "x > 0").message(),
            "A::x = 0. Violated constraint: x > 0");
  EXPECT_EQ(ViolatedConstraint("A::x", std::nan(""), "finite").message(),
            "A::x = nan. Violated constraint: finite");
  EXPECT_EQ(ViolatedConstraint("A::n", 1234567, ">= 1").message(),
            "A::n = 1234567. Violated constraint: >= 1");
  EXPECT_FALSE(ViolatedConstraint("A::n", -1, ">= 0").ok());
}

TEST(IntersectionVolumeOptionsTest, ValidatesThePitch) {
  EXPECT_TRUE(IntersectionVolumeOptions{}.Validate().ok());
  IntersectionVolumeOptions options;
  options.voxel_size_m = -1.0;
  const Status status = options.Validate();
  ASSERT_FALSE(status.ok());
  EXPECT_EQ(status.message(),
            "IntersectionVolumeOptions::voxel_size_m = -1. Violated constraint: voxel_size_m > 0 "
            "and finite");
  options.voxel_size_m = std::nan("");
  EXPECT_FALSE(options.Validate().ok());
  RayDevice device;
  const RayScene box(device, MakeTestBox(Vec3f::Zero(), Vec3f::Ones()));
  EXPECT_THROW(IntersectionVolumeCm3(box, box, options), std::invalid_argument);
}

// --- Contact ---------------------------------------------------------------------------------

TEST(ContactMapTest, ThresholdsTheCorrespondences) {
  TochField field;
  field.c = {1, 1, 1, 0, 1};
  field.d = (Eigen::VectorXf(5) << 0.001f, -0.002f, 0.0021f, 0.0f, 0.002f).finished();
  field.y = Points3f::Zero(5, 3);
  EXPECT_EQ(ContactMap(field), (std::vector<uint8_t>{1, 1, 0, 0, 1}));
  ContactOptions wide;
  wide.max_distance_m = 0.005;
  EXPECT_EQ(ContactMap(field, wide), (std::vector<uint8_t>{1, 1, 1, 0, 1}));
  ContactOptions invalid;
  invalid.max_distance_m = -0.001;
  EXPECT_EQ(invalid.Validate().message(),
            "ContactOptions::max_distance_m = -0.001. Violated constraint: max_distance_m >= 0 "
            "and finite");
  EXPECT_THROW(ContactMap(field, invalid), std::invalid_argument);
}

std::vector<uint8_t> RandomMap(std::mt19937& rng, int n) {
  std::bernoulli_distribution in_contact(0.3);
  std::vector<uint8_t> map(static_cast<size_t>(n));
  for (uint8_t& flag : map) flag = in_contact(rng);
  return map;
}

TEST(ContactIouTest, Identities) {
  constexpr int kNumPoints = 2000;
  constexpr double kIouTolerancePercent = 1e-12;
  std::mt19937 rng(kSeed);
  for (int trial = 0; trial < kNumTrials; ++trial) {
    const std::vector<uint8_t> a = RandomMap(rng, kNumPoints);
    const std::vector<uint8_t> b = RandomMap(rng, kNumPoints);
    std::vector<uint8_t> complement(a.size());
    for (size_t i = 0; i < a.size(); ++i) complement[i] = !a[i];
    ASSERT_NEAR(*ContactIouPercent(a, a), 100.0, kIouTolerancePercent) << "trial " << trial;
    ASSERT_NEAR(*ContactIouPercent(a, complement), 0.0, kIouTolerancePercent) << "trial " << trial;
    ASSERT_EQ(*ContactIouPercent(a, b), *ContactIouPercent(b, a)) << "trial " << trial;
    ASSERT_GE(*ContactIouPercent(a, b), 0.0);
    ASSERT_LE(*ContactIouPercent(a, b), 100.0);
  }
}

TEST(ContactIouTest, KnownValueAndEmptyMaps) {
  EXPECT_NEAR(*ContactIouPercent({1, 1, 0, 0}, {0, 1, 1, 0}), 100.0 / 3.0, 1e-12);
  EXPECT_FALSE(ContactIouPercent({0, 0, 0}, {0, 0, 0}).has_value());
  EXPECT_FALSE(ContactIouPercent({}, {}).has_value());
  EXPECT_EQ(*ContactIouPercent({0, 0, 1}, {0, 0, 0}), 0.0);
  EXPECT_THROW(ContactIouPercent({0, 1}, {0}), std::invalid_argument);
}

// --- Penetration -----------------------------------------------------------------------------

TEST_F(MetricsMeshTest, SphereSunkIntoABoxPenetratesByTheSinkDepth) {
  constexpr double kRadiusM = 0.01;
  constexpr double kSinkM = 0.005;
  constexpr float kTopM = 0.0f;
  const RayScene box =
      Scene(MakeTestBox(Vec3f(-0.05f, -0.05f, -0.05f), Vec3f(0.05f, 0.05f, kTopM)));
  const Mesh sphere = MakeTestIcosphere(Vec3d(0.0, 0.0, kTopM + kRadiusM - kSinkM), kRadiusM, 3);
  const PenetrationDepth depth = ComputePenetrationDepth(sphere.vertices, box);
  EXPECT_NEAR(depth.max_mm, kSinkM * kMmPerM, kFloatToleranceMm);
  EXPECT_GT(depth.mean_mm, 0.0);
  EXPECT_LT(depth.mean_mm, depth.max_mm);
  // The penetrating vertices are those below the top face; their depth is their height under it.
  int expected_count = 0;
  double expected_sum_mm = 0.0;
  for (int i = 0; i < sphere.num_vertices(); ++i) {
    if (sphere.vertices(i, 2) < kTopM) {
      ++expected_count;
      expected_sum_mm += (kTopM - sphere.vertices(i, 2)) * kMmPerM;
    }
  }
  EXPECT_EQ(depth.num_penetrating, expected_count);
  EXPECT_NEAR(depth.mean_mm, expected_sum_mm / expected_count, kFloatToleranceMm);
}

TEST_F(MetricsMeshTest, SphereAboveABoxDoesNotPenetrate) {
  const RayScene box = Scene(MakeTestBox(Vec3f(-0.05f, -0.05f, -0.05f), Vec3f(0.05f, 0.05f, 0)));
  const Mesh sphere = MakeTestIcosphere(Vec3d(0.0, 0.0, 0.011), 0.01, 3);
  const PenetrationDepth depth = ComputePenetrationDepth(sphere.vertices, box);
  EXPECT_EQ(depth.num_penetrating, 0);
  EXPECT_EQ(depth.max_mm, 0.0);
  EXPECT_EQ(depth.mean_mm, 0.0);
}

// --- Acceleration error and jitter -----------------------------------------------------------

std::vector<Points3d> RandomWalk(std::mt19937& rng, int frames, int n) {
  std::vector<Points3d> sequence = {RandomPoints(rng, n, 0.1)};
  for (int t = 1; t < frames; ++t)
    sequence.push_back(sequence.back() + RandomPoints(rng, n, 0.005));
  return sequence;
}

TEST(AccelerationErrorTest, ZeroForIdenticalSequences) {
  std::mt19937 rng(kSeed);
  const std::vector<Points3d> gt = RandomWalk(rng, 30, kNumKeypoints);
  EXPECT_EQ(AccelerationErrorMmPerFrameSq(gt, gt), 0.0);
}

TEST(AccelerationErrorTest, QuadraticOffsetGivesTwiceItsCoefficient) {
  // pred_t = gt_t + c·t² has a second difference of 2c more than gt's at every frame.
  constexpr int kNumFrames = 40;
  std::mt19937 rng(kSeed);
  for (int trial = 0; trial < 100; ++trial) {
    const std::vector<Points3d> gt = RandomWalk(rng, kNumFrames, kNumKeypoints);
    const Points3d c = RandomPoints(rng, kNumKeypoints, 0.0005);
    std::vector<Points3d> pred;
    for (int t = 0; t < kNumFrames; ++t) pred.push_back(gt[t] + static_cast<double>(t * t) * c);
    const double expected = kMmPerM * (2.0 * c).rowwise().norm().mean();
    constexpr double kToleranceMm = 1e-6;  // Rounding of positions up to ~1 m.
    ASSERT_NEAR(AccelerationErrorMmPerFrameSq(pred, gt), expected, kToleranceMm) << trial;
  }
}

TEST(AccelerationErrorTest, RejectsShortOrMismatchedSequences) {
  std::mt19937 rng(kSeed);
  const std::vector<Points3d> ten = RandomWalk(rng, 10, 5);
  EXPECT_THROW(AccelerationErrorMmPerFrameSq({ten[0], ten[1]}, {ten[0], ten[1]}),
               std::invalid_argument);
  EXPECT_THROW(AccelerationErrorMmPerFrameSq(ten, RandomWalk(rng, 9, 5)), std::invalid_argument);
  EXPECT_THROW(AccelerationErrorMmPerFrameSq(ten, RandomWalk(rng, 10, 6)), std::invalid_argument);
  EXPECT_THROW(JitterMmPerFrameSq({ten[0], ten[1]}), std::invalid_argument);
}

TEST(JitterTest, ZeroAtConstantVelocity) {
  constexpr int kNumFrames = 60;
  std::mt19937 rng(kSeed);
  for (int trial = 0; trial < 100; ++trial) {
    const Points3d x0 = RandomPoints(rng, kNumKeypoints, 0.1);
    const Points3d velocity = RandomPoints(rng, kNumKeypoints, 0.01);
    std::vector<Points3d> sequence;
    for (int t = 0; t < kNumFrames; ++t) sequence.push_back(x0 + static_cast<double>(t) * velocity);
    ASSERT_NEAR(JitterMmPerFrameSq(sequence), 0.0, kDoubleToleranceMm) << "trial " << trial;
  }
}

TEST(JitterTest, QuadraticMotionGivesTwiceItsCoefficient) {
  constexpr int kNumFrames = 20;
  std::mt19937 rng(kSeed);
  const Points3d x0 = RandomPoints(rng, kNumKeypoints, 0.1);
  const Points3d c = RandomPoints(rng, kNumKeypoints, 0.0005);
  std::vector<Points3d> sequence;
  for (int t = 0; t < kNumFrames; ++t) sequence.push_back(x0 + static_cast<double>(t * t) * c);
  EXPECT_NEAR(JitterMmPerFrameSq(sequence), kMmPerM * (2.0 * c).rowwise().norm().mean(), 1e-6);
}

}  // namespace
}  // namespace toch
