#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <random>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "toch/core/mesh.h"

namespace toch {
namespace {

namespace fs = std::filesystem;

constexpr uint32_t kSeed = 20240611;
constexpr int kNumTrials = 20;

/// A fresh directory per test under `::testing::TempDir()`, removed afterwards.
class MeshIoTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const ::testing::TestInfo* info = ::testing::UnitTest::GetInstance()->current_test_info();
    std::string name = std::string(info->test_suite_name()) + "_" + info->name();
    std::replace(name.begin(), name.end(), '/', '_');
    dir_ = fs::path(::testing::TempDir()) / "toch_mesh_io_test" / name;
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  fs::path Path(const std::string& filename) const { return dir_ / filename; }

  /// Writes `content` to a file in the test's directory and returns its path.
  fs::path WriteFile(const std::string& filename, const std::string& content) const {
    const fs::path path = Path(filename);
    // Replacing beats truncating, which can wait for a flush on ext4.
    fs::remove(path);
    std::ofstream(path, std::ios::binary) << content;
    return path;
  }

 private:
  fs::path dir_;
};

std::string ReadBytes(const fs::path& path) {
  std::ifstream file(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(file), std::istreambuf_iterator<char>());
}

/// The message of the `MeshIoError` that `ReadMesh(path)` throws, or a note that it threw none.
std::string ReadError(const fs::path& path) {
  try {
    ReadMesh(path);
  } catch (const MeshIoError& error) {
    return error.what();
  }
  return "<no MeshIoError>";
}

Mesh MakeMesh(std::vector<std::array<float, 3>> vertices, std::vector<std::array<int, 3>> faces) {
  Mesh mesh;
  mesh.vertices.resize(static_cast<Eigen::Index>(vertices.size()), 3);
  for (size_t i = 0; i < vertices.size(); ++i) {
    mesh.vertices.row(static_cast<Eigen::Index>(i)) << vertices[i][0], vertices[i][1],
        vertices[i][2];
  }
  mesh.faces.resize(static_cast<Eigen::Index>(faces.size()), 3);
  for (size_t f = 0; f < faces.size(); ++f) {
    mesh.faces.row(static_cast<Eigen::Index>(f)) << faces[f][0], faces[f][1], faces[f][2];
  }
  return mesh;
}

/// Exact equality: the same vertices bit for bit (up to the sign of zero) in the same order, and
/// the same faces.
::testing::AssertionResult MeshesEqual(const Mesh& actual, const Mesh& expected) {
  if (actual.num_vertices() != expected.num_vertices() ||
      actual.num_faces() != expected.num_faces()) {
    return ::testing::AssertionFailure()
           << "sizes differ: " << actual.num_vertices() << " vertices, " << actual.num_faces()
           << " faces vs " << expected.num_vertices() << ", " << expected.num_faces();
  }
  for (int i = 0; i < actual.num_vertices(); ++i) {
    if (actual.vertices.row(i) != expected.vertices.row(i)) {
      return ::testing::AssertionFailure() << "vertex " << i << " is " << actual.vertices.row(i)
                                           << ", expected " << expected.vertices.row(i);
    }
  }
  for (int f = 0; f < actual.num_faces(); ++f) {
    if (actual.faces.row(f) != expected.faces.row(f)) {
      return ::testing::AssertionFailure() << "face " << f << " is " << actual.faces.row(f)
                                           << ", expected " << expected.faces.row(f);
    }
  }
  return ::testing::AssertionSuccess();
}

/// A random triangle soup whose coordinates span many magnitudes, so that a lossy writer shows.
/// It is already welded and clean, so that reading it back must give it unchanged.
Mesh RandomMesh(std::mt19937& rng, int num_vertices, int num_faces) {
  std::uniform_real_distribution<float> unit(-1.0f, 1.0f);
  std::uniform_int_distribution<int> exponent(-6, 3);
  std::uniform_int_distribution<int> vertex(0, num_vertices - 1);
  Mesh mesh;
  mesh.vertices.resize(num_vertices, 3);
  for (int i = 0; i < num_vertices; ++i) {
    for (int axis = 0; axis < 3; ++axis) {
      mesh.vertices(i, axis) = unit(rng) * std::pow(10.0f, static_cast<float>(exponent(rng)));
    }
  }
  mesh.faces.resize(num_faces, 3);
  for (int f = 0; f < num_faces; ++f) {
    std::array<int, 3> corners;
    do {
      corners = {vertex(rng), vertex(rng), vertex(rng)};
    } while (corners[0] == corners[1] || corners[1] == corners[2] || corners[2] == corners[0]);
    mesh.faces.row(f) << corners[0], corners[1], corners[2];
  }
  WeldAndClean(mesh);
  return mesh;
}

/// The unit cube [-1, 1]^3 as six quads with their own four vertices each, as exporters split it
/// along UV seams: 24 vertices, 12 triangles, counter-clockwise seen from outside.
Mesh SplitCube() {
  // Each face: a normal axis, its sign and two tangent axes ordered so that u x v = normal.
  std::vector<std::array<float, 3>> vertices;
  std::vector<std::array<int, 3>> faces;
  for (int axis = 0; axis < 3; ++axis) {
    for (const float sign : {-1.0f, 1.0f}) {
      const int u = (axis + 1) % 3;
      const int v = (axis + 2) % 3;
      const int base = static_cast<int>(vertices.size());
      for (const auto& [a, b] : std::array<std::pair<float, float>, 4>{
               {{-1.0f, -1.0f}, {1.0f, -1.0f}, {1.0f, 1.0f}, {-1.0f, 1.0f}}}) {
        std::array<float, 3> p;
        p[axis] = sign;
        p[u] = a;
        p[v] = sign * b;
        vertices.push_back(p);
      }
      faces.push_back({base, base + 1, base + 2});
      faces.push_back({base, base + 2, base + 3});
    }
  }
  return MakeMesh(vertices, faces);
}

/// Edge counts of a triangle mesh: an edge with one face is on the boundary; a closed, consistently
/// oriented manifold has every directed edge once and its reverse once.
struct EdgeStats {
  int num_boundary = 0;
  int num_non_manifold = 0;
  int num_misoriented = 0;
};

EdgeStats CountEdges(const Mesh& mesh) {
  std::map<std::pair<int, int>, int> directed;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    for (int corner = 0; corner < 3; ++corner) {
      ++directed[{mesh.faces(f, corner), mesh.faces(f, (corner + 1) % 3)}];
    }
  }
  EdgeStats stats;
  for (const auto& [edge, count] : directed) {
    const auto reverse = directed.find({edge.second, edge.first});
    const int reverse_count = reverse == directed.end() ? 0 : reverse->second;
    if (count > 1) ++stats.num_misoriented;
    // Count each undirected edge once, from its smaller end or when it has no reverse.
    if (reverse_count == 0) {
      ++stats.num_boundary;
    } else if (edge.first < edge.second && count + reverse_count > 2) {
      ++stats.num_non_manifold;
    }
  }
  return stats;
}

double Area(const Mesh& mesh) {
  double area = 0.0;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const Vec3d a = mesh.vertices.row(mesh.faces(f, 0)).cast<double>().transpose();
    const Vec3d b = mesh.vertices.row(mesh.faces(f, 1)).cast<double>().transpose();
    const Vec3d c = mesh.vertices.row(mesh.faces(f, 2)).cast<double>().transpose();
    area += 0.5 * (b - a).cross(c - a).norm();
  }
  return area;
}

// ---------------------------------------------------------------------------------------------
// Round trips.

TEST_F(MeshIoTest, ObjRoundTripIsExact) {
  std::mt19937 rng(kSeed);
  for (int trial = 0; trial < kNumTrials; ++trial) {
    const Mesh mesh = RandomMesh(rng, 200, 400);
    const fs::path path = Path("mesh_" + std::to_string(trial) + ".obj");
    WriteMesh(path, mesh);
    EXPECT_TRUE(MeshesEqual(ReadMesh(path), mesh)) << "trial " << trial;
  }
}

TEST_F(MeshIoTest, PlyRoundTripIsExact) {
  std::mt19937 rng(kSeed);
  for (int trial = 0; trial < kNumTrials; ++trial) {
    const Mesh mesh = RandomMesh(rng, 200, 400);
    const fs::path path = Path("mesh_" + std::to_string(trial) + ".ply");
    WriteMesh(path, mesh);
    EXPECT_TRUE(MeshesEqual(ReadMesh(path), mesh)) << "trial " << trial;
  }
}

TEST_F(MeshIoTest, WritesObjInOrderWithOneBasedFaces) {
  const Mesh mesh =
      MakeMesh({{0.0f, 0.0f, 0.0f}, {0.1f, -2.5f, 1e-7f}, {3.0f, 1.0f, 0.0f}}, {{2, 0, 1}});
  const fs::path path = Path("tiny.obj");
  WriteMesh(path, mesh);
  EXPECT_EQ(ReadBytes(path), "v 0 0 0\nv 0.1 -2.5 1e-07\nv 3 1 0\nf 3 1 2\n");
}

TEST_F(MeshIoTest, WritesBinaryLittleEndianPly) {
  const Mesh mesh =
      MakeMesh({{1.0f, 0.0f, 0.0f}, {0.0f, 1.0f, 0.0f}, {0.0f, 0.0f, 1.0f}}, {{0, 1, 2}});
  const fs::path path = Path("tiny.ply");
  WriteMesh(path, mesh);
  const std::string bytes = ReadBytes(path);
  const std::string header =
      "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
      "property float y\nproperty float z\nelement face 1\n"
      "property list uchar int vertex_indices\nend_header\n";
  ASSERT_EQ(bytes.substr(0, header.size()), header);
  constexpr size_t kVertexBytes = 3 * 4;
  constexpr size_t kFaceBytes = 1 + 3 * 4;
  ASSERT_EQ(bytes.size(), header.size() + 3 * kVertexBytes + kFaceBytes);
  // 1.0f is 0x3F800000: little-endian puts 0x00 0x00 0x80 0x3F first.
  EXPECT_EQ(bytes.substr(header.size(), 4), std::string("\x00\x00\x80\x3F", 4));
  EXPECT_EQ(bytes.substr(header.size() + 3 * kVertexBytes),
            std::string("\x03\x00\x00\x00\x00\x01\x00\x00\x00\x02\x00\x00\x00", kFaceBytes));
}

TEST_F(MeshIoTest, WriteRejectsUnsupportedExtensionAndInvalidMesh) {
  const Mesh mesh =
      MakeMesh({{0.0f, 0.0f, 0.0f}, {1.0f, 0.0f, 0.0f}, {0.0f, 1.0f, 0.0f}}, {{0, 1, 2}});
  EXPECT_THROW(WriteMesh(Path("mesh.stl"), mesh), MeshIoError);
  const Mesh bad_index = MakeMesh({{0.0f, 0.0f, 0.0f}}, {{0, 0, 1}});
  EXPECT_THROW(WriteMesh(Path("bad.obj"), bad_index), std::invalid_argument);
  EXPECT_THROW(WriteMesh(Path("missing_dir") / "mesh.obj", mesh), MeshIoError);
}

// ---------------------------------------------------------------------------------------------
// PLY encodings.

enum class PlyEncoding { kAscii, kLittleEndian, kBigEndian };

/// Writes PLY bodies value by value in one encoding.
class PlyBodyWriter {
 public:
  explicit PlyBodyWriter(PlyEncoding encoding) : encoding_(encoding) {}

  template <typename T>
  void Put(T value) {
    if (encoding_ == PlyEncoding::kAscii) {
      std::array<char, 64> text;
      const auto result = std::to_chars(text.data(), text.data() + text.size(), value);
      body_.append(text.data(), result.ptr);
      body_ += ' ';
      return;
    }
    std::array<char, sizeof(T)> bytes;
    std::memcpy(bytes.data(), &value, sizeof(T));
    if ((encoding_ == PlyEncoding::kBigEndian) != HostIsBigEndian()) {
      std::reverse(bytes.begin(), bytes.end());
    }
    body_.append(bytes.data(), bytes.size());
  }

  void EndRow() {
    if (encoding_ == PlyEncoding::kAscii) body_ += '\n';
  }

  const std::string& body() const { return body_; }

 private:
  static bool HostIsBigEndian() {
    const uint16_t one = 1;
    unsigned char first;
    std::memcpy(&first, &one, 1);
    return first == 0;
  }

  PlyEncoding encoding_;
  std::string body_;
};

/// A PLY file of `mesh` that buries x, y, z among other vertex properties of several types, writes
/// x, y, z as `Coordinate` (float or double), adds elements to skip before and after, and stores
/// faces as `list uchar int vertex_indices` beside an extra face property.
template <typename Coordinate>
std::string EncodePly(const Mesh& mesh, PlyEncoding encoding) {
  constexpr int kNumMaterials = 2;
  constexpr int kNumLoops = 3;
  const char* const coordinate = std::is_same_v<Coordinate, double> ? "double" : "float";
  const char* const format = encoding == PlyEncoding::kAscii          ? "ascii"
                             : encoding == PlyEncoding::kLittleEndian ? "binary_little_endian"
                                                                      : "binary_big_endian";
  std::string ply = std::string("ply\nformat ") + format + " 1.0\ncomment made by mesh_io_test\n";
  ply += "element material " + std::to_string(kNumMaterials) + "\n";
  ply += "property uchar red\nproperty float power\nproperty int16 id\n";
  ply += "element vertex " + std::to_string(mesh.num_vertices()) + "\n";
  ply += "property uchar red\n";
  ply += std::string("property ") + coordinate + " x\n";
  ply += "property double confidence\nproperty list uchar float extra\n";
  ply += std::string("property ") + coordinate + " y\n";
  ply += "property short label\nproperty uint32 id\n";
  ply += std::string("property ") + coordinate + " z\n";
  ply += "element face " + std::to_string(mesh.num_faces()) + "\n";
  ply += "property uchar flags\nproperty list uchar int vertex_indices\n";
  ply += "element loop " + std::to_string(kNumLoops) + "\n";
  ply += "property list ushort uint vertices\nproperty char tag\n";
  ply += "end_header\n";

  PlyBodyWriter writer(encoding);
  for (int m = 0; m < kNumMaterials; ++m) {
    writer.Put<uint8_t>(static_cast<uint8_t>(200 + m));
    writer.Put<float>(0.5f * static_cast<float>(m));
    writer.Put<int16_t>(static_cast<int16_t>(-m));
    writer.EndRow();
  }
  for (int i = 0; i < mesh.num_vertices(); ++i) {
    writer.Put<uint8_t>(static_cast<uint8_t>(i % 256));
    writer.Put<Coordinate>(mesh.vertices(i, 0));
    writer.Put<double>(1.0 / (i + 1));
    writer.Put<uint8_t>(static_cast<uint8_t>(i % 3));
    for (int k = 0; k < i % 3; ++k) writer.Put<float>(static_cast<float>(k));
    writer.Put<Coordinate>(mesh.vertices(i, 1));
    writer.Put<int16_t>(static_cast<int16_t>(-i));
    writer.Put<uint32_t>(static_cast<uint32_t>(i) * 7u);
    writer.Put<Coordinate>(mesh.vertices(i, 2));
    writer.EndRow();
  }
  for (int f = 0; f < mesh.num_faces(); ++f) {
    writer.Put<uint8_t>(static_cast<uint8_t>(f % 2));
    writer.Put<uint8_t>(3);
    for (int corner = 0; corner < 3; ++corner) writer.Put<int32_t>(mesh.faces(f, corner));
    writer.EndRow();
  }
  for (int l = 0; l < kNumLoops; ++l) {
    writer.Put<uint16_t>(static_cast<uint16_t>(l + 1));
    for (int k = 0; k <= l; ++k) writer.Put<uint32_t>(static_cast<uint32_t>(k));
    writer.Put<int8_t>(static_cast<int8_t>(-l));
    writer.EndRow();
  }
  return ply + writer.body();
}

TEST_F(MeshIoTest, PlyAsciiLittleAndBigEndianAgree) {
  std::mt19937 rng(kSeed);
  for (int trial = 0; trial < kNumTrials; ++trial) {
    const Mesh mesh = RandomMesh(rng, 50, 80);
    for (const PlyEncoding encoding :
         {PlyEncoding::kAscii, PlyEncoding::kLittleEndian, PlyEncoding::kBigEndian}) {
      const int id = static_cast<int>(encoding);
      const fs::path as_float = WriteFile("float.ply", EncodePly<float>(mesh, encoding));
      EXPECT_TRUE(MeshesEqual(ReadMesh(as_float), mesh)) << "trial " << trial << " float " << id;
      const fs::path as_double = WriteFile("double.ply", EncodePly<double>(mesh, encoding));
      EXPECT_TRUE(MeshesEqual(ReadMesh(as_double), mesh)) << "trial " << trial << " double " << id;
    }
  }
}

TEST_F(MeshIoTest, PlyAcceptsVertexIndexListOfOtherIntegerTypesAndPolygons) {
  const fs::path path =
      WriteFile("quad.ply",
                "ply\r\n"
                "format ascii 1.0\r\n"
                "element vertex 4\r\n"
                "property float32 x\r\nproperty float32 y\r\nproperty float32 z\r\n"
                "element face 1\r\n"
                "property list int uint16 vertex_index\r\n"
                "end_header\r\n"
                "0 0 0\r\n1 0 0\r\n1 1 0\r\n0 1 0\r\n"
                "4 0 1 2 3\r\n");
  const Mesh mesh = ReadMesh(path);
  EXPECT_EQ(mesh.num_vertices(), 4);
  EXPECT_TRUE(MeshesEqual(
      mesh, MakeMesh({{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}}, {{0, 1, 2}, {0, 2, 3}})));
}

// ---------------------------------------------------------------------------------------------
// Welding and cleaning.

TEST_F(MeshIoTest, WeldsCubeWithSplitSeamsIntoClosedManifold) {
  const Mesh split = SplitCube();
  ASSERT_EQ(split.num_vertices(), 24);
  for (const char* filename : {"cube.obj", "cube.ply"}) {
    const fs::path path = Path(filename);
    WriteMesh(path, split);
    const Mesh cube = ReadMesh(path);
    EXPECT_EQ(cube.num_vertices(), 8) << filename;
    EXPECT_EQ(cube.num_faces(), 12) << filename;
    const EdgeStats edges = CountEdges(cube);
    EXPECT_EQ(edges.num_boundary, 0) << filename;
    EXPECT_EQ(edges.num_non_manifold, 0) << filename;
    EXPECT_EQ(edges.num_misoriented, 0) << filename;
    // Still counter-clockwise from outside: each normal points away from the centre.
    for (int f = 0; f < cube.num_faces(); ++f) {
      const Vec3f a = cube.vertices.row(cube.faces(f, 0)).transpose();
      const Vec3f b = cube.vertices.row(cube.faces(f, 1)).transpose();
      const Vec3f c = cube.vertices.row(cube.faces(f, 2)).transpose();
      EXPECT_GT((b - a).cross(c - a).dot(a + b + c), 0.0f) << filename << " face " << f;
    }
  }
}

TEST_F(MeshIoTest, ReadWithoutWeldKeepsTheFileExactly) {
  const Mesh split = SplitCube();
  MeshReadOptions raw;
  raw.weld = false;
  for (const char* filename : {"cube.obj", "cube.ply"}) {
    WriteMesh(Path(filename), split);
    EXPECT_TRUE(MeshesEqual(ReadMesh(Path(filename), raw), split)) << filename;
  }
  const Mesh degenerate = MakeMesh({{0, 0, 0}, {1, 0, 0}, {2, 0, 0}}, {{0, 1, 2}, {0, 0, 1}});
  WriteMesh(Path("degenerate.ply"), degenerate);
  EXPECT_TRUE(MeshesEqual(ReadMesh(Path("degenerate.ply"), raw), degenerate));
}

TEST_F(MeshIoTest, WeldKeepsFirstOccurrenceOrder) {
  Mesh mesh = SplitCube();
  const Points3f original = mesh.vertices;
  WeldAndClean(mesh);
  // The survivors are the first occurrences of each distinct position, in their original order.
  std::vector<int> first_occurrences;
  for (int i = 0; i < original.rows(); ++i) {
    bool seen = false;
    for (int j = 0; j < i; ++j) seen = seen || original.row(j) == original.row(i);
    if (!seen) first_occurrences.push_back(i);
  }
  ASSERT_EQ(mesh.num_vertices(), static_cast<int>(first_occurrences.size()));
  for (int i = 0; i < mesh.num_vertices(); ++i) {
    EXPECT_EQ(mesh.vertices.row(i), original.row(first_occurrences[i])) << "vertex " << i;
  }
}

TEST_F(MeshIoTest, WeldWithToleranceMergesJitteredCopies) {
  constexpr int kGrid = 5;
  constexpr float kSpacing = 0.01f;
  constexpr double kTolerance = 1e-4;
  constexpr float kJitter = 4e-5f;
  std::mt19937 rng(kSeed);
  std::uniform_real_distribution<float> jitter(-kJitter, kJitter);
  for (int trial = 0; trial < kNumTrials; ++trial) {
    // A grid of distinct points far apart, then jittered copies of each, shuffled.
    Points3f points(2 * kGrid * kGrid * kGrid, 3);
    int n = 0;
    for (int x = 0; x < kGrid; ++x) {
      for (int y = 0; y < kGrid; ++y) {
        for (int z = 0; z < kGrid; ++z) points.row(n++) << x * kSpacing, y * kSpacing, z * kSpacing;
      }
    }
    for (int i = 0; i < kGrid * kGrid * kGrid; ++i) {
      points.row(n++) = points.row(i) + Eigen::RowVector3f(jitter(rng), jitter(rng), jitter(rng));
    }
    std::vector<int> order(static_cast<size_t>(n));
    for (int i = 0; i < n; ++i) order[static_cast<size_t>(i)] = i;
    std::shuffle(order.begin(), order.end(), rng);
    Mesh mesh;
    mesh.vertices.resize(n, 3);
    for (int i = 0; i < n; ++i) mesh.vertices.row(i) = points.row(order[static_cast<size_t>(i)]);
    mesh.faces.resize(n - 2, 3);
    for (int f = 0; f < n - 2; ++f) mesh.faces.row(f) << f, f + 1, f + 2;

    Mesh exact = mesh;
    WeldAndClean(exact, 0.0, false);
    EXPECT_EQ(exact.num_vertices(), n);

    const Mesh before = mesh;
    WeldAndClean(mesh, kTolerance, false);
    ASSERT_EQ(mesh.num_vertices(), kGrid * kGrid * kGrid) << "trial " << trial;
    // Every corner moved by at most the tolerance, and the first vertex stays first.
    for (int f = 0; f < mesh.num_faces(); ++f) {
      for (int corner = 0; corner < 3; ++corner) {
        const float moved = (mesh.vertices.row(mesh.faces(f, corner)) -
                             before.vertices.row(before.faces(f, corner)))
                                .cwiseAbs()
                                .maxCoeff();
        EXPECT_LE(moved, kTolerance) << "trial " << trial << " face " << f;
      }
    }
    EXPECT_EQ(mesh.vertices.row(0), before.vertices.row(0));
  }
}

TEST_F(MeshIoTest, WeldMergesSignedZeros) {
  Mesh mesh = MakeMesh({{0.0f, 1.0f, 0.0f}, {-0.0f, 1.0f, -0.0f}}, {});
  WeldAndClean(mesh);
  EXPECT_EQ(mesh.num_vertices(), 1);
}

TEST_F(MeshIoTest, WeldRejectsInvalidArguments) {
  Mesh mesh = SplitCube();
  EXPECT_THROW(WeldAndClean(mesh, -1e-3), std::invalid_argument);
  EXPECT_THROW(WeldAndClean(mesh, std::nan("")), std::invalid_argument);
  MeshReadOptions options;
  options.weld_tolerance = -1.0;
  EXPECT_THROW(ReadMesh(Path("cube.obj"), options), std::invalid_argument);
  Mesh bad = MakeMesh({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, {{0, 1, 3}});
  EXPECT_THROW(WeldAndClean(bad), std::invalid_argument);
}

TEST_F(MeshIoTest, DropsDegenerateFaces) {
  // Vertex 3 duplicates vertex 1, so face 1 collapses after welding; face 2 is collinear.
  const std::string obj =
      "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 0 0\nv 2 0 0\n"
      "f 1 2 3\n"
      "f 1 2 4\n"
      "f 1 2 5\n"
      "f 3 2 1\n";
  const fs::path path = WriteFile("degenerate.obj", obj);
  const Mesh mesh = ReadMesh(path);
  EXPECT_TRUE(MeshesEqual(
      mesh, MakeMesh({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {2, 0, 0}}, {{0, 1, 2}, {2, 1, 0}})));

  MeshReadOptions keep;
  keep.drop_degenerate_faces = false;
  const Mesh kept = ReadMesh(path, keep);
  EXPECT_EQ(kept.num_vertices(), 4);
  EXPECT_TRUE(MeshesEqual(kept, MakeMesh({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {2, 0, 0}},
                                         {{0, 1, 2}, {0, 1, 1}, {0, 1, 3}, {2, 1, 0}})));
}

// ---------------------------------------------------------------------------------------------
// OBJ records.

TEST_F(MeshIoTest, ObjFanTriangulatesPolygons) {
  // A regular hexagon: its fan from the first vertex has four triangles and the polygon's area.
  constexpr int kSides = 6;
  constexpr double kPi = 3.14159265358979323846;
  std::string obj;
  for (int k = 0; k < kSides; ++k) {
    const double angle = 2.0 * kPi * k / kSides;
    obj += "v " + std::to_string(std::cos(angle)) + " " + std::to_string(std::sin(angle)) + " 0\n";
  }
  obj += "f 1 2 3 4 5 6\n";
  const Mesh mesh = ReadMesh(WriteFile("hexagon.obj", obj));
  ASSERT_EQ(mesh.num_faces(), kSides - 2);
  for (int f = 0; f < mesh.num_faces(); ++f) {
    EXPECT_EQ(mesh.faces.row(f), Eigen::RowVector3i(0, f + 1, f + 2));
  }
  constexpr double kAreaTolerance = 1e-4;
  EXPECT_NEAR(Area(mesh), 1.5 * std::sqrt(3.0), kAreaTolerance);
}

TEST_F(MeshIoTest, ObjAcceptsEveryFaceVertexForm) {
  const std::string vertices = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvn 0 0 1\n";
  const Mesh expected =
      MakeMesh({{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}}, {{0, 1, 2}, {0, 2, 3}});
  for (const char* faces : {"f 1 2 3\nf 1 3 4\n", "f 1/1 2/2 3/1\nf 1/1 3/1 4/2\n",
                            "f 1//1 2//1 3//1\nf 1//1 3//1 4//1\n",
                            "f 1/1/1 2/2/1 3/1/1\nf 1/2/1 3/2/1 4/2/1\n", "f 1 2 3 4\n"}) {
    EXPECT_TRUE(MeshesEqual(ReadMesh(WriteFile("forms.obj", vertices + faces)), expected)) << faces;
  }
}

TEST_F(MeshIoTest, ObjNegativeIndicesCountBackFromTheLatestVertex) {
  const std::string obj =
      "v 0 0 0\nv 1 0 0\nv 0 1 0\n"
      "f -3 -2 -1\n"
      "v 0 0 1\n"
      "f -4/-1/-1 -2 -1//-1\n";
  const Mesh mesh = ReadMesh(WriteFile("negative.obj", obj));
  EXPECT_TRUE(MeshesEqual(
      mesh, MakeMesh({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}}, {{0, 1, 2}, {0, 2, 3}})));
}

TEST_F(MeshIoTest, ObjIgnoresOtherRecords) {
  const std::string obj =
      "# a comment\r\n"
      "mtllib box.mtl\r\n"
      "o box\r\n"
      "\r\n"
      "g side\r\n"
      "v 0 0 0 1.0\r\n"
      "vn 0 0 1\r\n"
      "v 1 0 0 0.5 0.25 0.125\r\n"
      "vt 0.5 0.5\r\n"
      "\tv\t0  1 0 # trailing comment\r\n"
      "usemtl paper\r\n"
      "s off\r\n"
      "vp 0.1 0.2\r\n"
      "l 1 2\r\n"
      "f 1 2 3\r\n";
  const Mesh mesh = ReadMesh(WriteFile("records.obj", obj));
  EXPECT_TRUE(MeshesEqual(mesh, MakeMesh({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, {{0, 1, 2}})));
}

// ---------------------------------------------------------------------------------------------
// Errors.

struct MalformedCase {
  const char* name;
  const char* content;
  int line;
  const char* reason;
};

class MalformedObjTest : public MeshIoTest, public ::testing::WithParamInterface<MalformedCase> {};

TEST_P(MalformedObjTest, NamesFileLineAndReason) {
  const MalformedCase& c = GetParam();
  const fs::path path = WriteFile("bad.obj", c.content);
  const std::string message = ReadError(path);
  EXPECT_NE(message.find(path.string() + ":" + std::to_string(c.line) + ": "), std::string::npos)
      << message;
  EXPECT_NE(message.find(c.reason), std::string::npos) << message;
}

constexpr char kTriangle[] = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";

INSTANTIATE_TEST_SUITE_P(
    Cases, MalformedObjTest,
    ::testing::Values(
        MalformedCase{"NonNumericCoordinate", "v 0 0 0\n# ok\nv 1 abc 0\n", 3, "'abc'"},
        MalformedCase{"TrailingGarbage", "v 0 0 0\nv 1.0x 0 0\n", 2, "'1.0x'"},
        MalformedCase{"NonFinite", "v 0 nan 0\n", 1, "not a finite float"},
        MalformedCase{"TooFewCoordinates", "\n\nv 1 2\n", 3, "2 coordinates"},
        MalformedCase{"FaceWithTwoVertices", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n", 4, "2 vertices"},
        MalformedCase{"IndexZero", "v 0 0 0\nv 1 0 0\nv 0 1 0\n\nf 0 1 2\n", 5, "index 0"},
        MalformedCase{"IndexPastEnd", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", 4, "out of range"},
        MalformedCase{"ForwardReference", "v 0 0 0\nv 1 0 0\nf 1 2 3\nv 0 1 0\n", 3,
                      "out of range"},
        MalformedCase{"NegativePastStart", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -4 1 2\n", 4,
                      "out of range"},
        MalformedCase{"NonNumericIndex", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x/1\n", 4, "'x/1'"}),
    [](const ::testing::TestParamInfo<MalformedCase>& info) { return info.param.name; });

class MalformedPlyTest : public MeshIoTest, public ::testing::WithParamInterface<MalformedCase> {};

TEST_P(MalformedPlyTest, NamesFileLineAndReason) {
  const MalformedCase& c = GetParam();
  const fs::path path = WriteFile("bad.ply", c.content);
  const std::string message = ReadError(path);
  EXPECT_NE(message.find(path.string() + ":" + std::to_string(c.line) + ": "), std::string::npos)
      << message;
  EXPECT_NE(message.find(c.reason), std::string::npos) << message;
}

INSTANTIATE_TEST_SUITE_P(
    Cases, MalformedPlyTest,
    ::testing::Values(
        MalformedCase{"NoMagic", "obj\nformat ascii 1.0\nend_header\n", 1, "'ply'"},
        MalformedCase{"UnsupportedFormat", "ply\nformat binary_middle_endian 1.0\nend_header\n", 2,
                      "'binary_middle_endian'"},
        MalformedCase{"UnsupportedVersion", "ply\nformat ascii 2.0\nend_header\n", 2, "'2.0'"},
        MalformedCase{"UnknownType",
                      "ply\nformat ascii 1.0\nelement vertex 1\nproperty floot x\nend_header\n", 4,
                      "'floot'"},
        MalformedCase{"FloatListCount",
                      "ply\nformat ascii 1.0\nelement face 1\n"
                      "property list float int vertex_indices\nend_header\n",
                      4, "'float'"},
        MalformedCase{"PropertyBeforeElement", "ply\nformat ascii 1.0\nproperty float x\n", 3,
                      "before any element"},
        MalformedCase{"BadElementCount", "ply\nformat ascii 1.0\nelement vertex -3\n", 3,
                      "element <name> <count>"},
        MalformedCase{"NoFormat", "ply\nelement vertex 0\nend_header\n", 3, "'format'"},
        MalformedCase{"NoEndHeader", "ply\nformat ascii 1.0\nelement vertex 0\n", 3, "end_header"},
        MalformedCase{"MissingZ",
                      "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                      "property float y\nend_header\n0 0\n",
                      3, "'z'"},
        MalformedCase{"NonNumericValue",
                      "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\n"
                      "property float y\nproperty float z\nend_header\n0 0 0\n1 zero 0\n",
                      9, "'zero'"},
        MalformedCase{"IndexOutOfRange",
                      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                      "property float y\nproperty float z\nelement face 1\n"
                      "property list uchar int vertex_indices\nend_header\n"
                      "0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n",
                      13, "out of range"},
        MalformedCase{"ValueOutOfTypeRange",
                      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                      "property float y\nproperty float z\nelement face 1\n"
                      "property list uchar int vertex_indices\nend_header\n"
                      "0 0 0\n1 0 0\n0 1 0\n300 0 1 2\n",
                      13, "'300'"}),
    [](const ::testing::TestParamInfo<MalformedCase>& info) { return info.param.name; });

TEST_F(MeshIoTest, TruncatedBinaryPlyNamesElementAndIndex) {
  std::mt19937 rng(kSeed);
  const Mesh mesh = RandomMesh(rng, 10, 12);
  ASSERT_EQ(mesh.num_vertices(), 10);
  ASSERT_EQ(mesh.num_faces(), 12);
  const fs::path path = Path("mesh.ply");
  WriteMesh(path, mesh);
  const std::string bytes = ReadBytes(path);
  const std::string end_header = "end_header\n";
  const size_t body = bytes.find(end_header) + end_header.size();
  constexpr size_t kVertexBytes = 12;
  constexpr size_t kFaceBytes = 13;
  ASSERT_EQ(bytes.size(), body + 10 * kVertexBytes + 12 * kFaceBytes);

  const size_t in_vertex_4 = body + 4 * kVertexBytes + 5;
  const fs::path short_vertices = WriteFile("short_vertices.ply", bytes.substr(0, in_vertex_4));
  const std::string vertex_error = ReadError(short_vertices);
  EXPECT_EQ(vertex_error.rfind(short_vertices.string() + ": ", 0), 0u) << vertex_error;
  EXPECT_NE(vertex_error.find("element 'vertex' index 4 of 10"), std::string::npos) << vertex_error;

  const size_t in_face_7 = body + 10 * kVertexBytes + 7 * kFaceBytes + 6;
  const std::string face_error =
      ReadError(WriteFile("short_faces.ply", bytes.substr(0, in_face_7)));
  EXPECT_NE(face_error.find("element 'face' index 7 of 12"), std::string::npos) << face_error;
  EXPECT_NE(face_error.find("unexpected end"), std::string::npos) << face_error;
}

TEST_F(MeshIoTest, TruncatedSkippedElementNamesIt) {
  const fs::path path =
      WriteFile("skipped.ply",
                "ply\nformat binary_big_endian 1.0\nelement vertex 0\nproperty float x\n"
                "property float y\nproperty float z\nelement normal 4\nproperty float nx\n"
                "end_header\n" +
                    std::string(9, '\0'));
  EXPECT_NE(ReadError(path).find("element 'normal' index 2 of 4"), std::string::npos)
      << ReadError(path);
}

TEST_F(MeshIoTest, MissingFileNamesPath) {
  const fs::path path = Path("no_such_mesh.obj");
  const std::string message = ReadError(path);
  EXPECT_NE(message.find(path.string()), std::string::npos) << message;
  EXPECT_NE(ReadError(Path("no_such_dir") / "m.ply").find("no_such_dir"), std::string::npos);
}

TEST_F(MeshIoTest, UnsupportedExtensionNamesIt) {
  const std::string message = ReadError(WriteFile("mesh.off", "OFF\n"));
  EXPECT_NE(message.find("'.off'"), std::string::npos) << message;
  EXPECT_NE(message.find(".stl, .gltf or .glb"), std::string::npos) << message;
  EXPECT_NE(ReadError(WriteFile("mesh", "")).find("''"), std::string::npos);
}

// --- STL and glTF ---------------------------------------------------------------------------

/// Whether `actual` has the triangles of `expected`, corner by corner, at the same positions (the
/// vertex numbering may differ: STL and glTF keep no shared vertices of their own).
::testing::AssertionResult SameTriangles(const Mesh& actual, const Mesh& expected) {
  if (actual.num_faces() != expected.num_faces()) {
    return ::testing::AssertionFailure()
           << actual.num_faces() << " faces, expected " << expected.num_faces();
  }
  for (int f = 0; f < actual.num_faces(); ++f) {
    for (int k = 0; k < 3; ++k) {
      if (actual.vertices.row(actual.faces(f, k)) != expected.vertices.row(expected.faces(f, k))) {
        return ::testing::AssertionFailure()
               << "face " << f << " corner " << k << " is at "
               << actual.vertices.row(actual.faces(f, k)) << ", expected "
               << expected.vertices.row(expected.faces(f, k));
      }
    }
  }
  return ::testing::AssertionSuccess();
}

void AppendLittleEndian(std::string& out, const void* value, size_t size) {
  const auto* bytes = static_cast<const unsigned char*>(value);
  for (size_t i = 0; i < size; ++i) out += static_cast<char>(bytes[i]);  // The host is x86.
}

std::string AsciiStl(const Mesh& mesh) {
  std::string out = "solid test\n";
  std::array<char, 64> buffer;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    out += "  facet normal 0 0 0\n    outer loop\n";
    for (int k = 0; k < 3; ++k) {
      out += "      vertex";
      for (int axis = 0; axis < 3; ++axis) {
        const auto end = std::to_chars(buffer.data(), buffer.data() + buffer.size(),
                                       mesh.vertices(mesh.faces(f, k), axis));
        out += ' ';
        out.append(buffer.data(), end.ptr);
      }
      out += '\n';
    }
    out += "    endloop\n  endfacet\n";
  }
  return out + "endsolid test\n";
}

std::string BinaryStl(const Mesh& mesh, const std::string& header) {
  std::string out = header;
  out.resize(80, ' ');
  const auto count = static_cast<uint32_t>(mesh.num_faces());
  AppendLittleEndian(out, &count, 4);
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const float normal[3] = {0.0f, 0.0f, 1.0f};
    AppendLittleEndian(out, normal, 12);
    for (int k = 0; k < 3; ++k) {
      for (int axis = 0; axis < 3; ++axis) {
        AppendLittleEndian(out, &mesh.vertices(mesh.faces(f, k), axis), 4);
      }
    }
    out += std::string(2, '\0');
  }
  return out;
}

TEST_F(MeshIoTest, StlAsciiAndBinaryReadAsTheSameWeldedMesh) {
  std::mt19937 rng(kSeed);
  for (int trial = 0; trial < kNumTrials; ++trial) {
    const Mesh mesh = RandomMesh(rng, 10, 14);
    const Mesh ascii = ReadMesh(WriteFile("ascii.stl", AsciiStl(mesh)));
    EXPECT_TRUE(SameTriangles(ascii, mesh)) << "trial " << trial;
    // A binary header may begin with "solid" too; the size tells them apart.
    const Mesh binary = ReadMesh(WriteFile("binary.STL", BinaryStl(mesh, "solid exported")));
    EXPECT_TRUE(SameTriangles(binary, mesh)) << "trial " << trial;
    EXPECT_TRUE(MeshesEqual(binary, ascii)) << "trial " << trial;
    // Welded: the corners of the soup join again.
    EXPECT_LE(ascii.num_vertices(), mesh.num_vertices());
  }
}

TEST_F(MeshIoTest, StlErrorsNameTheLine) {
  const std::string two_corners =
      "solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nendloop\nendfacet\n";
  std::string message = ReadError(WriteFile("short.stl", two_corners));
  EXPECT_NE(message.find("short.stl:7: a facet has 2 vertices, expected 3"), std::string::npos)
      << message;
  message = ReadError(WriteFile("word.stl", "solid s\nfacet\nvertex 0 x 0\n"));
  EXPECT_NE(message.find("word.stl:3: invalid vertex coordinate 'x'"), std::string::npos)
      << message;
  message = ReadError(WriteFile("other.stl", "ply\nformat ascii 1.0\n"));
  EXPECT_NE(message.find("other.stl:1: not an STL file"), std::string::npos) << message;
  std::string truncated = BinaryStl(MakeMesh({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, {{0, 1, 2}}), "b");
  truncated.pop_back();
  message = ReadError(WriteFile("truncated.stl", truncated));
  EXPECT_NE(message.find("truncated.stl"), std::string::npos) << message;
}

/// The JSON of a glTF with one mesh of `mesh`'s positions and indices (float32, uint32) in buffer
/// 0 at `uri` (absent for a GLB), instantiated by a node with `node` as extra JSON members.
std::string GltfJson(const Mesh& mesh, const std::string& uri, const std::string& node) {
  const size_t positions = 12 * static_cast<size_t>(mesh.num_vertices());
  const size_t indices = 12 * static_cast<size_t>(mesh.num_faces());
  const Eigen::RowVector3f lo = mesh.vertices.colwise().minCoeff();
  const Eigen::RowVector3f hi = mesh.vertices.colwise().maxCoeff();
  const auto vec = [](const Eigen::RowVector3f& v) {
    return "[" + std::to_string(v(0)) + "," + std::to_string(v(1)) + "," + std::to_string(v(2)) +
           "]";
  };
  return R"({"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],)"
         R"("nodes":[{"mesh":0)" + node + R"(}],)"
         R"("meshes":[{"primitives":[{"attributes":{"POSITION":0},"indices":1}]}],)"
         R"("buffers":[{"byteLength":)" + std::to_string(positions + indices) +
         (uri.empty() ? "" : R"(,"uri":")" + uri + "\"") + R"(}],)"
         R"("bufferViews":[{"buffer":0,"byteOffset":0,"byteLength":)" + std::to_string(positions) +
         R"(},{"buffer":0,"byteOffset":)" + std::to_string(positions) + R"(,"byteLength":)" +
         std::to_string(indices) + R"(}],)"
         R"("accessors":[{"bufferView":0,"componentType":5126,"count":)" +
         std::to_string(mesh.num_vertices()) + R"(,"type":"VEC3","min":)" + vec(lo) +
         R"(,"max":)" + vec(hi) + R"(},{"bufferView":1,"componentType":5125,"count":)" +
         std::to_string(3 * mesh.num_faces()) + R"(,"type":"SCALAR"}]})";
}

std::string GltfBuffer(const Mesh& mesh) {
  std::string out;
  AppendLittleEndian(out, mesh.vertices.data(), 4 * static_cast<size_t>(mesh.vertices.size()));
  AppendLittleEndian(out, mesh.faces.data(), 4 * static_cast<size_t>(mesh.faces.size()));
  return out;
}

std::string Glb(const std::string& json, const std::string& buffer) {
  std::string padded_json = json;
  while (padded_json.size() % 4 != 0) padded_json += ' ';
  std::string padded_buffer = buffer;
  while (padded_buffer.size() % 4 != 0) padded_buffer += '\0';
  std::string out = "glTF";
  const uint32_t version = 2;
  const auto total = static_cast<uint32_t>(12 + 8 + padded_json.size() + 8 + padded_buffer.size());
  AppendLittleEndian(out, &version, 4);
  AppendLittleEndian(out, &total, 4);
  const auto json_length = static_cast<uint32_t>(padded_json.size());
  AppendLittleEndian(out, &json_length, 4);
  out += "JSON" + padded_json;
  const auto buffer_length = static_cast<uint32_t>(padded_buffer.size());
  AppendLittleEndian(out, &buffer_length, 4);
  out += std::string("BIN") + '\0' + padded_buffer;
  return out;
}

TEST_F(MeshIoTest, GltfAndGlbReadTheSceneWithItsTransforms) {
  const Mesh cube = MakeMesh({{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0},
                              {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}},
                             {{0, 2, 1}, {0, 3, 2}, {4, 5, 6}, {4, 6, 7}, {0, 1, 5}, {0, 5, 4},
                              {1, 2, 6}, {1, 6, 5}, {2, 3, 7}, {2, 7, 6}, {3, 0, 4}, {3, 4, 7}});
  ASSERT_TRUE(IsClosedAndOriented(cube));
  WriteFile("cube.bin", GltfBuffer(cube));
  EXPECT_TRUE(MeshesEqual(ReadMesh(WriteFile("cube.gltf", GltfJson(cube, "cube.bin", ""))), cube));
  EXPECT_TRUE(
      MeshesEqual(ReadMesh(WriteFile("cube.glb", Glb(GltfJson(cube, "", ""), GltfBuffer(cube)))),
                  cube));

  // A node that moves and mirrors the mesh: the positions move, and the winding is reversed so
  // that the surface still faces outwards.
  const Mesh moved = ReadMesh(WriteFile(
      "moved.gltf", GltfJson(cube, "cube.bin", R"(,"translation":[0.5,0,0],"scale":[-2,1,1])")));
  ASSERT_EQ(moved.num_faces(), cube.num_faces());
  EXPECT_TRUE(IsClosedAndOriented(moved));
  EXPECT_GT(SignedVolume(moved), 0.0);
  EXPECT_FLOAT_EQ(moved.vertices.col(0).minCoeff(), -1.5f);
  EXPECT_FLOAT_EQ(moved.vertices.col(0).maxCoeff(), 0.5f);
  EXPECT_NEAR(SignedVolume(moved), 2.0, 1e-6);
}

TEST_F(MeshIoTest, GltfErrorsNameTheFile) {
  std::string message = ReadError(WriteFile("broken.gltf", "{not json"));
  EXPECT_NE(message.find("broken.gltf: not a readable glTF file"), std::string::npos) << message;
  message = ReadError(Path("absent.glb"));
  EXPECT_NE(message.find("absent.glb: cannot open"), std::string::npos) << message;
  const Mesh triangle = MakeMesh({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, {{0, 1, 5}});
  message = ReadError(WriteFile("index.glb", Glb(GltfJson(triangle, "", ""), GltfBuffer(triangle))));
  EXPECT_NE(message.find("index 5 out of range (3 vertices)"), std::string::npos) << message;
  EXPECT_THROW(WriteMesh(Path("out.stl"), triangle), MeshIoError);
}

TEST_F(MeshIoTest, ExtensionIsCaseInsensitive) {
  const Mesh mesh = ReadMesh(WriteFile("UPPER.OBJ", std::string(kTriangle) + "f 1 2 3\n"));
  EXPECT_EQ(mesh.num_faces(), 1);
}

TEST_F(MeshIoTest, CorruptedFilesGiveAValidMeshOrMeshIoError) {
  constexpr int kNumCorruptions = 300;
  constexpr int kMaxFlips = 4;
  std::mt19937 rng(kSeed);
  const Mesh mesh = RandomMesh(rng, 12, 16);
  WriteMesh(Path("valid.obj"), mesh);
  WriteMesh(Path("valid.ply"), mesh);
  const std::vector<std::pair<std::string, std::string>> originals = {
      {"obj", ReadBytes(Path("valid.obj"))},
      {"ply", ReadBytes(Path("valid.ply"))},
      {"ply", EncodePly<float>(mesh, PlyEncoding::kAscii)},
      {"ply", EncodePly<double>(mesh, PlyEncoding::kBigEndian)}};
  int num_files = 0;
  for (const auto& [extension, original] : originals) {
    std::uniform_int_distribution<size_t> position(0, original.size() - 1);
    std::uniform_int_distribution<int> num_flips(1, kMaxFlips);
    std::uniform_int_distribution<int> byte(0, 255);
    for (int trial = 0; trial < kNumCorruptions; ++trial) {
      std::string corrupted = original;
      for (int k = num_flips(rng); k > 0; --k) {
        corrupted[position(rng)] = static_cast<char>(byte(rng));
      }
      if (trial % 3 == 0) corrupted.resize(position(rng));
      const fs::path path =
          WriteFile("corrupted_" + std::to_string(num_files++) + "." + extension, corrupted);
      try {
        const Mesh read = ReadMesh(path);
        EXPECT_TRUE(read.vertices.allFinite()) << extension << " trial " << trial;
        if (read.num_faces() > 0) {
          EXPECT_GE(read.faces.minCoeff(), 0) << extension << " trial " << trial;
          EXPECT_LT(read.faces.maxCoeff(), read.num_vertices()) << extension << " trial " << trial;
        }
      } catch (const MeshIoError& error) {
        EXPECT_EQ(std::string(error.what()).rfind(path.string() + ":", 0), 0u) << error.what();
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Real scans.

/// What reading a scan must give, as checked against the files.
struct YcbScan {
  const char* name;
  const char* filename;
  int num_vertices;
  int num_faces;
  int num_non_manifold_edges;
};

class YcbMeshTest : public ::testing::TestWithParam<YcbScan> {};

TEST_P(YcbMeshTest, ReadsAsClosedSurface) {
  constexpr int kNumStoredVertices = 8194;
  constexpr int kNumStoredFaces = 16384;
  constexpr float kMaxExtent = 0.5f;
  constexpr float kMinExtent = 0.01f;
  const YcbScan& scan = GetParam();
  const fs::path path = fs::path(TOCH_SOURCE_DIR) / "data" / "ycb" / scan.filename;
  ASSERT_TRUE(fs::exists(path)) << path;
  const Mesh mesh = ReadMesh(path);
  EXPECT_EQ(mesh.num_vertices(), scan.num_vertices);
  EXPECT_EQ(mesh.num_faces(), scan.num_faces);
  ASSERT_GT(mesh.num_faces(), 0);
  EXPECT_GE(mesh.faces.minCoeff(), 0);
  EXPECT_LT(mesh.faces.maxCoeff(), mesh.num_vertices());
  const EdgeStats edges = CountEdges(mesh);
  EXPECT_EQ(edges.num_boundary, 0);
  EXPECT_EQ(edges.num_non_manifold, scan.num_non_manifold_edges);
  // A non-manifold edge has four faces, two each way; every other edge is used once each way.
  EXPECT_EQ(edges.num_misoriented, 2 * scan.num_non_manifold_edges);
  // The Euler characteristic of a sphere, counting each pair of opposite half-edges as an edge.
  EXPECT_EQ(mesh.num_vertices() - 3 * mesh.num_faces() / 2 + mesh.num_faces(), 2);
  // As stored, before welding, both are closed oriented manifolds.
  MeshReadOptions raw;
  raw.weld = false;
  const Mesh stored = ReadMesh(path, raw);
  EXPECT_EQ(stored.num_vertices(), kNumStoredVertices);
  EXPECT_EQ(stored.num_faces(), kNumStoredFaces);
  const EdgeStats stored_edges = CountEdges(stored);
  EXPECT_EQ(stored_edges.num_boundary, 0);
  EXPECT_EQ(stored_edges.num_non_manifold, 0);
  EXPECT_EQ(stored_edges.num_misoriented, 0);
  // Hand-sized objects in metres.
  const Eigen::RowVector3f extent =
      mesh.vertices.colwise().maxCoeff() - mesh.vertices.colwise().minCoeff();
  EXPECT_LT(extent.maxCoeff(), kMaxExtent) << extent;
  EXPECT_GT(extent.minCoeff(), kMinExtent) << extent;
}

// Both files store 8194 positions and 16384 triangles forming a closed, oriented, genus-0
// manifold. The mustard bottle has two distinct vertices at one position (1-based 6704 and 6708,
// joined by two sliver triangles); welding them drops the slivers and pinches one edge into a
// non-manifold edge with four faces. The surface stays closed.
INSTANTIATE_TEST_SUITE_P(
    Scans, YcbMeshTest,
    ::testing::Values(YcbScan{"SugarBox", "004_sugar_box_textured.obj", 8194, 16384, 0},
                      YcbScan{"MustardBottle", "006_mustard_bottle_textured.obj", 8193, 16382, 1}),
    [](const ::testing::TestParamInfo<YcbScan>& info) { return info.param.name; });

}  // namespace
}  // namespace toch
