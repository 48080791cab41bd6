// Repair of scanned meshes at registration (mesh_repair.h): the winding number, each repair step on
// small meshes, the rejection of meshes that enclose no volume, and the TOCH field on damaged
// copies of the two YCB scans against the intact ones.

#include "toch/core/mesh_repair.h"

#include <gtest/gtest.h>
#include <spdlog/sinks/ringbuffer_sink.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <memory>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "toch/core/field.h"
#include "toch/core/hand_model.h"
#include "toch/core/primitives.h"
#include "toch/core/sampling.h"

namespace toch {
namespace {

namespace fs = std::filesystem;

constexpr double kWindingTolerance = 1e-9;

Mesh WithoutFaces(const Mesh& mesh, const std::set<int>& removed) {
  Mesh out;
  out.vertices = mesh.vertices;
  out.faces.resize(mesh.num_faces() - static_cast<int>(removed.size()), 3);
  int n = 0;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    if (!removed.count(f)) out.faces.row(n++) = mesh.faces.row(f);
  }
  return out;
}

void AppendFace(Mesh& mesh, int a, int b, int c) {
  mesh.faces.conservativeResize(mesh.num_faces() + 1, 3);
  mesh.faces.row(mesh.num_faces() - 1) << a, b, c;
}

/// The faces within `radius` of face `centre`'s first corner: a patch to cut out.
std::set<int> PatchAround(const Mesh& mesh, int centre, float radius) {
  const Eigen::RowVector3f c = mesh.vertices.row(mesh.faces(centre, 0));
  std::set<int> patch;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    bool inside = true;
    for (int k = 0; k < 3; ++k) inside &= (mesh.vertices.row(mesh.faces(f, k)) - c).norm() < radius;
    if (inside) patch.insert(f);
  }
  return patch;
}

TEST(WindingNumberTest, OneInsideZeroOutsideHalfOnAFacePlane) {
  const Mesh sphere = MakeSphere(0.05f, 16, 32);
  EXPECT_NEAR(WindingNumber(sphere, Vec3d(0.0, 0.01, -0.02)), 1.0, kWindingTolerance);
  EXPECT_NEAR(WindingNumber(sphere, Vec3d(0.2, 0.0, 0.0)), 0.0, kWindingTolerance);
  const Mesh box = MakeBox(Vec3f(0.02f, 0.03f, 0.04f));
  EXPECT_NEAR(WindingNumber(box, Vec3d(0.0, 0.0, 0.0)), 1.0, kWindingTolerance);
  EXPECT_NEAR(WindingNumber(box, Vec3d(0.0199, 0.011, 0.013)), 1.0, kWindingTolerance);
  EXPECT_NEAR(WindingNumber(box, Vec3d(0.0201, 0.011, 0.013)), 0.0, kWindingTolerance);
  // Reversed, the surface counts -1 inside.
  Mesh inverted = box;
  inverted.faces.col(1).swap(inverted.faces.col(2));
  EXPECT_NEAR(WindingNumber(inverted, Vec3d(0.0, 0.0, 0.0)), -1.0, kWindingTolerance);
}

TEST(WindingNumberTest, AHoleLowersItOnlyNearTheHole) {
  const Mesh sphere = MakeSphere(0.05f, 16, 32);
  const Mesh open = WithoutFaces(sphere, {0, 1, 2});
  const double w = WindingNumber(open, Vec3d(0.0, 0.0, 0.0));
  EXPECT_LT(w, 1.0);
  EXPECT_GT(w, 0.95);
}

TEST(RepairMeshTest, LeavesAClosedOrientedMeshUnchanged) {
  for (const Mesh& mesh : {MakeSphere(0.05f, 12, 24), MakeBox(Vec3f(0.02f, 0.03f, 0.04f)),
                           MakeTorus(0.05f, 0.015f, 24, 12)}) {
    Mesh repaired = mesh;
    const MeshRepairReport report = RepairMesh(repaired);
    EXPECT_FALSE(report.changed()) << report.Summary();
    EXPECT_TRUE(report.closed_and_oriented);
    EXPECT_EQ(report.Summary(), "closed and consistently oriented");
    EXPECT_EQ(repaired.faces, mesh.faces);
    EXPECT_EQ(repaired.vertices, mesh.vertices);
  }
}

TEST(RepairMeshTest, ReversesFlippedFacesBackExactly) {
  const Mesh sphere = MakeSphere(0.05f, 12, 24);
  Mesh damaged = sphere;
  const std::vector<int> flipped = {0, 7, 30, 31, 100, 200};
  for (int f : flipped) std::swap(damaged.faces(f, 1), damaged.faces(f, 2));
  ASSERT_FALSE(IsClosedAndOriented(damaged));
  const MeshRepairReport report = RepairMesh(damaged);
  EXPECT_EQ(report.faces_flipped, static_cast<int>(flipped.size()));
  EXPECT_TRUE(report.closed_and_oriented);
  EXPECT_EQ(damaged.faces, sphere.faces);
}

TEST(RepairMeshTest, TurnsAnInsideOutMeshOutwards) {
  const Mesh box = MakeBox(Vec3f(0.02f, 0.03f, 0.04f));
  Mesh inverted = box;
  inverted.faces.col(1).swap(inverted.faces.col(2));
  ASSERT_LT(SignedVolume(inverted), 0.0);
  const MeshRepairReport report = RepairMesh(inverted);
  EXPECT_EQ(report.faces_flipped, box.num_faces());
  EXPECT_EQ(inverted.faces, box.faces);
}

TEST(RepairMeshTest, ClosesSmallHolesAndKeepsTheVolume) {
  const Mesh sphere = MakeSphere(0.05f, 24, 48);
  const Mesh open = WithoutFaces(sphere, PatchAround(sphere, 300, 0.012f));
  ASSERT_FALSE(IsClosedAndOriented(open));
  Mesh repaired = open;
  const MeshRepairReport report = RepairMesh(repaired);
  EXPECT_EQ(report.holes_filled, 1);
  EXPECT_GT(report.faces_added, 2);
  EXPECT_EQ(repaired.num_vertices(), sphere.num_vertices() + 1);
  EXPECT_TRUE(report.closed_and_oriented) << report.Summary();
  EXPECT_NEAR(SignedVolume(repaired), SignedVolume(sphere), 1e-3 * SignedVolume(sphere));
}

TEST(RepairMeshTest, LeavesHolesOverTheLimitOpen) {
  const Mesh sphere = MakeSphere(0.05f, 24, 48);
  Mesh open = WithoutFaces(sphere, PatchAround(sphere, 300, 0.012f));
  MeshRepairOptions options;
  options.max_hole_edges = 3;
  const MeshRepairReport report = RepairMesh(open, options);
  EXPECT_EQ(report.holes_filled, 0);
  EXPECT_GT(report.boundary_edges, 3);
  EXPECT_FALSE(report.closed_and_oriented);
  EXPECT_NE(report.Summary().find("open edges"), std::string::npos) << report.Summary();
}

TEST(RepairMeshTest, RemovesDuplicatedFacesAndZeroVolumePairs) {
  const Mesh box = MakeBox(Vec3f(0.02f, 0.03f, 0.04f));
  Mesh damaged = box;
  AppendFace(damaged, box.faces(0, 0), box.faces(0, 1), box.faces(0, 2));  // A copy.
  AppendFace(damaged, box.faces(3, 1), box.faces(3, 2), box.faces(3, 0));  // A rotated copy.
  // A zero-volume pair: the same triangle both ways, on three corners of the box.
  AppendFace(damaged, 0, 1, 7);
  AppendFace(damaged, 0, 7, 1);
  const MeshRepairReport report = RepairMesh(damaged);
  EXPECT_EQ(report.duplicate_faces_removed, 4);
  EXPECT_TRUE(report.closed_and_oriented);
  EXPECT_EQ(damaged.faces, box.faces);
}

TEST(PrepareObjectMeshTest, RejectsASheetWithTheReasonAndTheFix) {
  Mesh sheet;
  sheet.vertices.resize(4, 3);
  sheet.vertices << 0, 0, 0, 0.1f, 0, 0, 0.1f, 0.1f, 0, 0, 0.1f, 0;
  sheet.faces.resize(2, 3);
  sheet.faces << 0, 1, 2, 0, 2, 3;
  MeshRepairOptions options;
  options.max_hole_edges = 0;
  try {
    PrepareObjectMesh(sheet, "object 'card'", options);
    FAIL() << "a sheet was accepted";
  } catch (const std::invalid_argument& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find("object 'card'"), std::string::npos) << message;
    EXPECT_NE(message.find("encloses no volume"), std::string::npos) << message;
    EXPECT_NE(message.find("watertight"), std::string::npos) << message;
  }
}

TEST(PrepareObjectMeshTest, AcceptsABowlWhoseRimIsTooLongToCloseAndReportsIt) {
  // A hemisphere: half a sphere, its rim over the limit. Its winding number still encloses the
  // volume under the dome, so it is kept, with its open edges reported.
  const Mesh sphere = MakeSphere(0.05f, 24, 48);
  std::set<int> lower;
  for (int f = 0; f < sphere.num_faces(); ++f) {
    float z = 0.0f;
    for (int k = 0; k < 3; ++k) z += sphere.vertices(sphere.faces(f, k), 2);
    if (z < 0.0f) lower.insert(f);
  }
  Mesh hemisphere = WithoutFaces(sphere, lower);
  MeshRepairOptions options;
  options.max_hole_edges = 16;
  const MeshRepairReport report = PrepareObjectMesh(hemisphere, "bowl", options);
  EXPECT_EQ(report.holes_filled, 0);
  EXPECT_EQ(report.boundary_edges, 48);
  EXPECT_FALSE(report.closed_and_oriented);
}

TEST(PrepareObjectMeshTest, RejectsNoFaces) {
  Mesh empty;
  EXPECT_THROW(PrepareObjectMesh(empty, "nothing"), std::invalid_argument);
}

/// The log lines written while it lives.
class LogCapture {
 public:
  LogCapture() : sink_(std::make_shared<spdlog::sinks::ringbuffer_sink_mt>(kLines)) {
    spdlog::default_logger()->sinks().push_back(sink_);
  }
  ~LogCapture() {
    auto& sinks = spdlog::default_logger()->sinks();
    sinks.erase(std::remove(sinks.begin(), sinks.end(), sink_), sinks.end());
  }
  std::string Text() const {
    std::string text;
    for (const std::string& line : sink_->last_formatted()) text += line;
    return text;
  }

 private:
  static constexpr size_t kLines = 16;
  std::shared_ptr<spdlog::sinks::ringbuffer_sink_mt> sink_;
};

TEST(PrepareObjectMeshTest, WarnsOfMillimetresAndAcceptsThem) {
  LogCapture log;
  Mesh box = MakeBox(Vec3f(40.0f, 30.0f, 20.0f));
  const MeshRepairReport report = PrepareObjectMesh(box, "box_mm");
  EXPECT_TRUE(report.closed_and_oriented);
  const std::string text = log.Text();
  EXPECT_NE(text.find("box_mm: the mesh is 80 units across"), std::string::npos) << text;
  EXPECT_NE(text.find("millimetres"), std::string::npos) << text;
  LogCapture quiet;
  Mesh metres = MakeBox(Vec3f(0.04f, 0.03f, 0.02f));
  PrepareObjectMesh(metres, "box_m");
  EXPECT_EQ(quiet.Text(), "");
}

TEST(PrepareObjectMeshTest, LogsWhatItRepaired) {
  LogCapture log;
  Mesh box = MakeBox(Vec3f(0.04f, 0.03f, 0.02f));
  std::swap(box.faces(2, 1), box.faces(2, 2));
  PrepareObjectMesh(box, "object 'crate'");
  EXPECT_NE(log.Text().find("object 'crate': repaired the mesh: reversed 1 face"),
            std::string::npos)
      << log.Text();
}

// --- The YCB scans, damaged -------------------------------------------------------------------

/// A grasp-sized field setting: the default hand, its centroid placed a little inside the object
/// under each of a few surface points, so that the field has contact, inside and outside points.
struct FieldCounts {
  int correspondences = 0;
  int contacts = 0;
};

constexpr int kNumFieldPoints = 20000;
constexpr int kNumPlacements = 8;
constexpr float kPlacementDepthM = 0.008f;
constexpr float kContactDistanceM = 0.002f;
constexpr double kMaxRelativeChange = 0.01;

/// The field of the hand placements against `object`, at `points` with the normals of `object`'s
/// closest faces (the registered mesh's own normals, at the intact mesh's points).
FieldCounts CountField(const RayDevice& device, const Mesh& object, const Points3f& points,
                       const std::vector<Vec3f>& placements) {
  const HandModel& hand = HandModel::Default();
  const Mesh templ = hand.Template();
  FieldComputer computer(device, object, templ.faces, templ.vertices);
  Points3f normals(points.rows(), 3);
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    const auto closest = computer.object_scene().Closest(points.row(i).transpose());
    const int f = closest->face;
    const Vec3f a = object.vertices.row(object.faces(f, 0));
    const Vec3f b = object.vertices.row(object.faces(f, 1));
    const Vec3f c = object.vertices.row(object.faces(f, 2));
    normals.row(i) = (b - a).cross(c - a).normalized().transpose();
  }
  const Eigen::RowVector3f centroid = templ.vertices.colwise().mean();
  FieldCounts counts;
  for (const Vec3f& at : placements) {
    Points3f posed = templ.vertices;
    posed.rowwise() += at.transpose() - centroid;
    const TochField field = computer.Compute(points, normals, posed);
    for (int i = 0; i < field.size(); ++i) {
      if (!field.c[i]) continue;
      ++counts.correspondences;
      if (std::abs(field.d(i)) <= kContactDistanceM) ++counts.contacts;
    }
  }
  return counts;
}

struct Damage {
  std::string name;
  bool flip = false;
  bool holes = false;
  bool duplicates = false;
};

class YcbDamageTest : public ::testing::TestWithParam<std::tuple<std::string, Damage>> {};

TEST_P(YcbDamageTest, FieldStaysWithinOnePercentOfTheIntactMesh) {
  const auto& [filename, damage] = GetParam();
  const fs::path path = fs::path(TOCH_SOURCE_DIR) / "data" / "ycb" / filename;
  ASSERT_TRUE(fs::exists(path)) << path;
  Mesh intact = ReadMesh(path);
  PrepareObjectMesh(intact, path.string());

  const SurfaceSamples samples = SampleSurface(intact, kNumFieldPoints, 7);
  std::vector<Vec3f> placements;
  std::vector<int> placement_faces;
  for (int k = 0; k < kNumPlacements; ++k) {
    const int i = k * (kNumFieldPoints / kNumPlacements);
    placements.push_back(samples.points.row(i).transpose() -
                         kPlacementDepthM * samples.normals.row(i).transpose());
    placement_faces.push_back(samples.faces[i]);
  }

  // The damage: faces reversed at random, holes cut under the hand placements (where the field
  // is), duplicated faces and zero-volume pairs added.
  std::mt19937 rng(11);
  Mesh damaged = intact;
  if (damage.flip) {
    std::bernoulli_distribution flip(0.05);
    for (int f = 0; f < damaged.num_faces(); ++f) {
      if (flip(rng)) std::swap(damaged.faces(f, 1), damaged.faces(f, 2));
    }
  }
  if (damage.holes) {
    std::set<int> cut;
    for (int k = 0; k < 3; ++k) {
      const std::set<int> patch = PatchAround(intact, placement_faces[k], 0.006f);
      cut.insert(patch.begin(), patch.end());
    }
    ASSERT_GT(cut.size(), 3u);
    damaged = WithoutFaces(damaged, cut);
  }
  if (damage.duplicates) {
    std::uniform_int_distribution<int> face(0, damaged.num_faces() - 1);
    for (int k = 0; k < 5; ++k) {
      const int f = face(rng), g = face(rng);
      const int a = damaged.faces(g, 0), b = damaged.faces(g, 1), c = damaged.faces(g, 2);
      AppendFace(damaged, damaged.faces(f, 0), damaged.faces(f, 1), damaged.faces(f, 2));
      AppendFace(damaged, a, b, c);
      AppendFace(damaged, a, c, b);
    }
  }
  ASSERT_FALSE(IsClosedAndOriented(damaged));

  const RayDevice device;
  const FieldCounts reference = CountField(device, intact, samples.points, placements);
  ASSERT_GT(reference.contacts, 200);

  Mesh repaired = damaged;
  const MeshRepairReport report = PrepareObjectMesh(repaired, filename + " (" + damage.name + ")");
  EXPECT_EQ(report.faces_flipped > 0, damage.flip) << report.Summary();
  EXPECT_EQ(report.holes_filled >= 3, damage.holes) << report.Summary();
  EXPECT_EQ(report.duplicate_faces_removed, damage.duplicates ? 15 : 0) << report.Summary();
  const FieldCounts counts = CountField(device, repaired, samples.points, placements);
  EXPECT_LE(std::abs(counts.contacts - reference.contacts), kMaxRelativeChange * reference.contacts)
      << report.Summary() << ": " << counts.contacts << " contacts against " << reference.contacts;
  EXPECT_LE(std::abs(counts.correspondences - reference.correspondences),
            kMaxRelativeChange * reference.correspondences)
      << counts.correspondences << " correspondences against " << reference.correspondences;

  if (damage.flip) {
    // Unrepaired, the reversed faces' normals point into the object and their points lose their
    // correspondences: the check above can fail.
    const FieldCounts raw = CountField(device, damaged, samples.points, placements);
    EXPECT_GT(std::abs(raw.correspondences - reference.correspondences),
              kMaxRelativeChange * reference.correspondences);
  }
}

INSTANTIATE_TEST_SUITE_P(
    Scans, YcbDamageTest,
    ::testing::Combine(::testing::Values("004_sugar_box_textured.obj",
                                         "006_mustard_bottle_textured.obj"),
                       ::testing::Values(Damage{"Flipped", true, false, false},
                                         Damage{"Holes", false, true, false},
                                         Damage{"Duplicates", false, false, true},
                                         Damage{"All", true, true, true})),
    [](const auto& info) {
      std::string name = std::get<0>(info.param).substr(4, 5) + std::get<1>(info.param).name;
      name.erase(std::remove_if(name.begin(), name.end(), [](char c) { return !std::isalnum(c); }),
                 name.end());
      return name;
    });

}  // namespace
}  // namespace toch
