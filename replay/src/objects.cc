#include "toch/replay/objects.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <map>
#include <random>
#include <stdexcept>
#include <utility>

#include "random.h"
#include "toch/core/primitives.h"

namespace toch::replay {
namespace {

constexpr double kPi = 3.14159265358979323846;
/// Longitude sectors of every surface of revolution, at scale 1.
constexpr int kLatheSegments = 64;

/// How finely a family is tessellated: every step count of scale 1 (a profile's segments, the
/// sectors of a revolution, a grid's cells) times `scale`, rounded. At scale 1 each count is the
/// literal one, so `MakeObject(family, seed)` keeps its bytes.
class Tessellation {
 public:
  explicit Tessellation(double scale) : scale_(scale) {}
  /// `n` steps at this scale, at least `at_least`.
  int Steps(int n, int at_least = 1) const {
    return std::max(at_least, static_cast<int>(std::lround(n * scale_)));
  }

 private:
  double scale_;
};

/// A profile `(r, z)` in the half plane `r >= 0` of a surface of revolution about z.
class Profile {
 public:
  void Add(double r, double z) { points_.emplace_back(std::max(r, 0.0), z); }
  /// The segment to `(r, z)` from the last point, in `n` steps (the last point excluded).
  void LineTo(double r, double z, int n) {
    const Eigen::Vector2d from = points_.back();
    for (int i = 1; i <= n; ++i) {
      const double s = static_cast<double>(i) / n;
      Add(from.x() + s * (r - from.x()), from.y() + s * (z - from.y()));
    }
  }
  /// The arc about `(cr, cz)` of `radius` from angle `a0` to `a1` (radians, from +r towards +z),
  /// in `n` steps, the first point excluded.
  void ArcTo(double cr, double cz, double radius, double a0, double a1, int n) {
    for (int i = 1; i <= n; ++i) {
      const double a = a0 + (a1 - a0) * static_cast<double>(i) / n;
      Add(cr + radius * std::cos(a), cz + radius * std::sin(a));
    }
  }
  const std::vector<Eigen::Vector2d>& points() const { return points_; }

 private:
  std::vector<Eigen::Vector2d> points_;
};

/// Flips every face when the mesh encloses a negative volume.
void OrientOutward(Mesh& mesh) {
  if (SignedVolume(mesh) < 0.0) mesh.faces.col(1).swap(mesh.faces.col(2));
}

/// The surface of revolution of `profile` about z. The profile's first and last points lie on
/// the axis (`r = 0`) and become poles; the others become rings of `kLatheSegments` vertices at
/// the tessellation's scale.
Mesh Lathe(const Profile& profile, const Tessellation& t) {
  const auto& p = profile.points();
  const int rings = static_cast<int>(p.size()) - 2;
  if (rings < 1 || p.front().x() != 0.0 || p.back().x() != 0.0) {
    throw std::logic_error("Lathe: the profile must start and end on the axis");
  }
  const int n = t.Steps(kLatheSegments, 3);
  Mesh mesh;
  mesh.vertices.resize(2 + rings * n, 3);
  mesh.vertices.row(0) = Vec3f(0.0f, 0.0f, static_cast<float>(p.front().y()));
  for (int i = 0; i < rings; ++i) {
    for (int s = 0; s < n; ++s) {
      const double phi = 2.0 * kPi * s / n;
      const Eigen::Vector2d& q = p[i + 1];
      mesh.vertices.row(1 + i * n + s) =
          Vec3f(static_cast<float>(q.x() * std::cos(phi)),
                static_cast<float>(q.x() * std::sin(phi)), static_cast<float>(q.y()));
    }
  }
  const int last = 1 + rings * n;
  mesh.vertices.row(last) = Vec3f(0.0f, 0.0f, static_cast<float>(p.back().y()));
  const auto at = [n](int ring, int s) { return 1 + ring * n + (s % n); };
  mesh.faces.resize(2 * n + 2 * n * (rings - 1), 3);
  int f = 0;
  for (int s = 0; s < n; ++s) mesh.faces.row(f++) << 0, at(0, s + 1), at(0, s);
  for (int i = 0; i + 1 < rings; ++i) {
    for (int s = 0; s < n; ++s) {
      mesh.faces.row(f++) << at(i, s), at(i, s + 1), at(i + 1, s + 1);
      mesh.faces.row(f++) << at(i, s), at(i + 1, s + 1), at(i + 1, s);
    }
  }
  for (int s = 0; s < n; ++s) mesh.faces.row(f++) << last, at(rings - 1, s), at(rings - 1, s + 1);
  OrientOutward(mesh);
  return mesh;
}

/// A profile from the bottom pole, out along the base, with a rounded corner of radius `fillet`
/// at `(radius, z0)`, up to `z1`, ending with a rounded corner into the top at `z1` and the top
/// pole.
Profile CappedProfile(double radius, double z0, double z1, double fillet, const Tessellation& t) {
  Profile p;
  p.Add(0.0, z0);
  p.LineTo(radius - fillet, z0, t.Steps(8));
  p.ArcTo(radius - fillet, z0 + fillet, fillet, -kPi / 2, 0.0, t.Steps(6));
  p.LineTo(radius, z1 - fillet, t.Steps(24));
  p.ArcTo(radius - fillet, z1 - fillet, fillet, 0.0, kPi / 2, t.Steps(6));
  p.LineTo(0.0, z1, t.Steps(8));
  return p;
}

/// Translates `mesh` so that its bounding box is centred on the origin.
void CentreOnBox(Mesh& mesh) {
  const Eigen::RowVector3f centre =
      0.5f * (mesh.vertices.colwise().minCoeff() + mesh.vertices.colwise().maxCoeff());
  mesh.vertices.rowwise() -= centre;
}

Mesh Sphere(Rng& rng, const Tessellation& t) {
  const double radius = rng.Uniform(0.02, 0.06);
  // Rings every pi / n of latitude, the last one a step below the top pole.
  const int n = t.Steps(32, 2);
  Profile p;
  p.Add(0.0, -radius);
  p.ArcTo(0.0, 0.0, radius, -kPi / 2, kPi / 2 - kPi / n, n - 1);
  p.Add(0.0, radius);
  return Lathe(p, t);
}

Mesh Ellipsoid(Rng& rng, const Tessellation& t) {
  const Eigen::Array3f semi(static_cast<float>(rng.Uniform(0.015, 0.07)),
                            static_cast<float>(rng.Uniform(0.015, 0.07)),
                            static_cast<float>(rng.Uniform(0.015, 0.07)));
  Mesh mesh = MakeSphere(1.0f, t.Steps(40, 2), t.Steps(kLatheSegments, 3));
  for (int i = 0; i < mesh.num_vertices(); ++i) {
    mesh.vertices.row(i) = (mesh.vertices.row(i).array() * semi.transpose()).matrix();
  }
  OrientOutward(mesh);
  return mesh;
}

Mesh RoundedBox(Rng& rng, const Tessellation& t) {
  const Eigen::Array3d half(rng.Uniform(0.015, 0.08), rng.Uniform(0.015, 0.08),
                            rng.Uniform(0.015, 0.08));
  const double rounding = rng.Uniform(0.003, 0.5 * half.minCoeff());
  const Eigen::Array3d inner = half - rounding;
  // A cube of half extent 1 whose faces are grids; grid lines at +-inner/half put the flat parts
  // and the rounded parts on separate lines. Each position q maps to
  // clamp(q) + rounding * normalize(q - clamp(q)) with clamp to the inner box.
  // Grid cells per side: 6 on each rounded edge and 10 on the flat part at scale 1, in that
  // ratio at other scales (12 * cells^2 triangles).
  const int cells = t.Steps(22, 3);
  const int kArc = std::max(1, static_cast<int>(std::lround(cells * 6.0 / 22.0)));
  const int kFlat = cells - 2 * kArc;
  const auto ticks = [&](int axis) {
    std::vector<double> t;
    for (int i = 0; i <= kArc; ++i) t.push_back(-half[axis] + rounding * i / kArc);
    for (int i = 1; i <= kFlat; ++i) t.push_back(-inner[axis] + 2.0 * inner[axis] * i / kFlat);
    for (int i = 1; i <= kArc; ++i) t.push_back(inner[axis] + rounding * i / kArc);
    return t;
  };
  const std::array<std::vector<double>, 3> tick = {ticks(0), ticks(1), ticks(2)};
  std::vector<Vec3f> vertices;
  std::vector<Eigen::Vector3i> faces;
  std::map<std::array<int, 3>, int> index;  // Grid coordinates -> vertex, to share the edges.
  const auto vertex = [&](const std::array<int, 3>& g) {
    const auto it = index.find(g);
    if (it != index.end()) return it->second;
    const Eigen::Array3d q(tick[0][g[0]], tick[1][g[1]], tick[2][g[2]]);
    const Eigen::Array3d c = q.max(-inner).min(inner);
    Eigen::Vector3d offset = (q - c).matrix();
    const double norm = offset.norm();
    const Eigen::Vector3d p = c.matrix() + (norm > 0.0 ? Eigen::Vector3d(rounding * offset / norm)
                                                       : Eigen::Vector3d::Zero());
    vertices.emplace_back(p.cast<float>());
    index.emplace(g, static_cast<int>(vertices.size()) - 1);
    return static_cast<int>(vertices.size()) - 1;
  };
  for (int axis = 0; axis < 3; ++axis) {
    const int u = (axis + 1) % 3, v = (axis + 2) % 3;
    const int nu = static_cast<int>(tick[u].size()), nv = static_cast<int>(tick[v].size());
    for (int side = 0; side < 2; ++side) {
      const int fixed = side == 0 ? 0 : static_cast<int>(tick[axis].size()) - 1;
      for (int i = 0; i + 1 < nu; ++i) {
        for (int j = 0; j + 1 < nv; ++j) {
          std::array<std::array<int, 3>, 4> g;
          const int corner[4][2] = {{i, j}, {i + 1, j}, {i + 1, j + 1}, {i, j + 1}};
          for (int k = 0; k < 4; ++k) {
            g[k][axis] = fixed;
            g[k][u] = corner[k][0];
            g[k][v] = corner[k][1];
          }
          int q[4];
          for (int k = 0; k < 4; ++k) q[k] = vertex(g[k]);
          // (u, v, axis) is right-handed: counter-clockwise in (u, v) faces +axis.
          if (side == 1) {
            faces.emplace_back(q[0], q[1], q[2]);
            faces.emplace_back(q[0], q[2], q[3]);
          } else {
            faces.emplace_back(q[0], q[2], q[1]);
            faces.emplace_back(q[0], q[3], q[2]);
          }
        }
      }
    }
  }
  Mesh mesh;
  mesh.vertices.resize(static_cast<int>(vertices.size()), 3);
  for (std::size_t i = 0; i < vertices.size(); ++i)
    mesh.vertices.row(static_cast<int>(i)) = vertices[i];
  mesh.faces.resize(static_cast<int>(faces.size()), 3);
  for (std::size_t i = 0; i < faces.size(); ++i) mesh.faces.row(static_cast<int>(i)) = faces[i];
  OrientOutward(mesh);
  return mesh;
}

Mesh Cylinder(Rng& rng, const Tessellation& t) {
  const double radius = rng.Uniform(0.015, 0.05);
  const double height = rng.Uniform(0.04, 0.22);
  return Lathe(CappedProfile(radius, 0.0, height, 0.002, t), t);
}

Mesh Capsule(Rng& rng, const Tessellation& t) {
  const double radius = rng.Uniform(0.015, 0.04);
  const double length = rng.Uniform(0.02, 0.15);
  // Each cap is a quarter arc of n steps; the top one stops a step below its pole.
  const int n = t.Steps(16, 2);
  Profile p;
  p.Add(0.0, -radius);
  p.ArcTo(0.0, 0.0, radius, -kPi / 2, 0.0, n);
  p.LineTo(radius, length, t.Steps(16));
  p.ArcTo(0.0, length, radius, 0.0, kPi / 2 - kPi / (2 * n), n - 1);
  p.Add(0.0, length + radius);
  return Lathe(p, t);
}

Mesh Cone(Rng& rng, const Tessellation& t) {
  const double bottom = rng.Uniform(0.02, 0.06);
  const double top = bottom * rng.Uniform(0.1, 0.7);
  const double height = rng.Uniform(0.04, 0.2);
  Profile p;
  p.Add(0.0, 0.0);
  p.LineTo(bottom, 0.0, t.Steps(10));
  p.LineTo(top, height, t.Steps(24));
  p.LineTo(0.0, height, t.Steps(6));
  return Lathe(p, t);
}

Mesh Torus(Rng& rng, const Tessellation& t) {
  const double major = rng.Uniform(0.03, 0.08);
  const double minor = rng.Uniform(0.008, std::min(0.025, 0.6 * major));
  Mesh mesh = MakeTorus(static_cast<float>(major), static_cast<float>(minor), t.Steps(96, 3),
                        t.Steps(24, 3));
  OrientOutward(mesh);
  return mesh;
}

/// A thick-walled open container's profile: the outer surface from the bottom pole up to the
/// rim at `height`, a rounded rim of the wall's thickness, the inner surface down to the inner
/// bottom pole. `outer(t)`, `t` in [0, 1], gives the outer radius at height `t * height`.
template <typename OuterRadius>
Profile ContainerProfile(double height, double wall, double base, OuterRadius outer,
                         const Tessellation& t) {
  const int kWall = t.Steps(24);
  Profile p;
  p.Add(0.0, 0.0);
  p.LineTo(outer(0.0), 0.0, t.Steps(8));
  for (int i = 1; i <= kWall; ++i) {
    const double t = static_cast<double>(i) / kWall;
    p.Add(outer(t), t * height);
  }
  const double rim = outer(1.0) - 0.5 * wall;
  p.ArcTo(rim, height, 0.5 * wall, 0.0, kPi, t.Steps(6));
  for (int i = kWall - 1; i >= 0; --i) {
    const double t = static_cast<double>(i) / kWall;
    const double z = base + t * (height - base);
    p.Add(std::max(outer(z / height) - wall, 0.002), z);
  }
  p.LineTo(0.0, base, t.Steps(8));
  return p;
}

Mesh Bowl(Rng& rng, const Tessellation& t) {
  const double radius = rng.Uniform(0.06, 0.11);
  const double height = rng.Uniform(0.04, 0.08);
  const double wall = rng.Uniform(0.004, 0.007);
  const double foot = radius * rng.Uniform(0.35, 0.55);
  const auto outer = [&](double t) { return foot + (radius - foot) * std::sin(0.5 * kPi * t); };
  return Lathe(ContainerProfile(height, wall, wall, outer, t), t);
}

/// Appends `part` (vertices and faces) to `mesh`.
void Append(Mesh& mesh, const Mesh& part) {
  const int nv = mesh.num_vertices(), nf = mesh.num_faces();
  mesh.vertices.conservativeResize(nv + part.num_vertices(), 3);
  mesh.vertices.bottomRows(part.num_vertices()) = part.vertices;
  mesh.faces.conservativeResize(nf + part.num_faces(), 3);
  mesh.faces.bottomRows(part.num_faces()) = part.faces.array() + nv;
}

Mesh Mug(Rng& rng, const Tessellation& t) {
  const double radius = rng.Uniform(0.035, 0.05);
  const double height = rng.Uniform(0.08, 0.12);
  const double wall = rng.Uniform(0.0055, 0.008);
  Mesh mesh = Lathe(ContainerProfile(height, wall, wall, [&](double) { return radius; }, t), t);
  // The handle: a torus in the y-z plane (symmetric under x -> -x), its tube's inner side
  // buried in the wall between the two surfaces, so that the union stays a valid solid.
  const double tube = std::min(0.005, wall - 0.0015);
  const double major = rng.Uniform(0.28, 0.36) * height;
  const double inner_radius = radius - wall;
  const double centre_y = inner_radius + 0.0005 + tube + major;
  Mesh handle = MakeTorus(static_cast<float>(major), static_cast<float>(tube), t.Steps(64, 3),
                          t.Steps(16, 3));
  OrientOutward(handle);
  for (int i = 0; i < handle.num_vertices(); ++i) {
    const Vec3f q = handle.vertices.row(i).transpose();
    // Torus axis z -> x: (x, y, z) -> (z, y, x) is a reflection; (z, x, y) is a rotation.
    handle.vertices.row(i) = Vec3f(q.z(), q.x() + static_cast<float>(centre_y),
                                   q.y() + static_cast<float>(0.5 * height + 0.0025));
  }
  Append(mesh, handle);
  return mesh;
}

Mesh Bottle(Rng& rng, const Tessellation& t) {
  const double radius = rng.Uniform(0.025, 0.045);
  const double height = rng.Uniform(0.15, 0.24);
  const double neck = rng.Uniform(0.010, 0.016);
  const double body = height * rng.Uniform(0.55, 0.68);
  const double shoulder = height * rng.Uniform(0.12, 0.18);
  const double fillet = 0.004;
  Profile p;
  p.Add(0.0, 0.0);
  p.LineTo(radius - fillet, 0.0, t.Steps(8));
  p.ArcTo(radius - fillet, fillet, fillet, -kPi / 2, 0.0, t.Steps(5));
  p.LineTo(radius, body, t.Steps(20));
  const int kShoulder = t.Steps(14);
  for (int i = 1; i <= kShoulder; ++i) {
    const double t = static_cast<double>(i) / kShoulder;
    const double blend = 0.5 - 0.5 * std::cos(kPi * t);
    p.Add(radius + (neck - radius) * blend, body + t * shoulder);
  }
  const double lip = height - 0.012;
  p.LineTo(neck, lip, t.Steps(8));
  p.LineTo(neck + 0.0015, lip, t.Steps(2));
  p.LineTo(neck + 0.0015, height - 0.0015, t.Steps(4));
  p.ArcTo(neck, height - 0.0015, 0.0015, 0.0, kPi / 2, t.Steps(3));
  p.LineTo(0.0, height, t.Steps(6));
  return Lathe(p, t);
}

}  // namespace

const std::array<ObjectFamily, kNumObjectFamilies>& AllObjectFamilies() {
  static const std::array<ObjectFamily, kNumObjectFamilies> all = {
      ObjectFamily::kSphere,   ObjectFamily::kEllipsoid, ObjectFamily::kRoundedBox,
      ObjectFamily::kCylinder, ObjectFamily::kCapsule,   ObjectFamily::kCone,
      ObjectFamily::kTorus,    ObjectFamily::kMug,       ObjectFamily::kBottle,
      ObjectFamily::kBowl};
  return all;
}

std::string_view ObjectFamilyName(ObjectFamily family) {
  switch (family) {
    case ObjectFamily::kSphere:
      return "sphere";
    case ObjectFamily::kEllipsoid:
      return "ellipsoid";
    case ObjectFamily::kRoundedBox:
      return "rounded_box";
    case ObjectFamily::kCylinder:
      return "cylinder";
    case ObjectFamily::kCapsule:
      return "capsule";
    case ObjectFamily::kCone:
      return "cone";
    case ObjectFamily::kTorus:
      return "torus";
    case ObjectFamily::kMug:
      return "mug";
    case ObjectFamily::kBottle:
      return "bottle";
    case ObjectFamily::kBowl:
      return "bowl";
  }
  return "unknown";
}

std::optional<ObjectFamily> ParseObjectFamily(std::string_view name) {
  for (ObjectFamily family : AllObjectFamilies()) {
    if (ObjectFamilyName(family) == name) return family;
  }
  return std::nullopt;
}

std::vector<ObjectFamily> DefaultFamilies(std::string_view split) {
  if (split == "train") {
    return {ObjectFamily::kSphere,   ObjectFamily::kEllipsoid, ObjectFamily::kRoundedBox,
            ObjectFamily::kCylinder, ObjectFamily::kCapsule,   ObjectFamily::kCone,
            ObjectFamily::kTorus};
  }
  if (split == "val") return {ObjectFamily::kBowl};
  if (split == "test") return {ObjectFamily::kMug, ObjectFamily::kBottle};
  return {};
}

namespace {

/// The family's mesh of `seed` at the tessellation `t`, centred on its box.
Mesh FamilyMesh(ObjectFamily family, std::uint64_t seed, const Tessellation& t) {
  Rng rng(seed);
  Mesh mesh;
  switch (family) {
    case ObjectFamily::kSphere:
      mesh = Sphere(rng, t);
      break;
    case ObjectFamily::kEllipsoid:
      mesh = Ellipsoid(rng, t);
      break;
    case ObjectFamily::kRoundedBox:
      mesh = RoundedBox(rng, t);
      break;
    case ObjectFamily::kCylinder:
      mesh = Cylinder(rng, t);
      break;
    case ObjectFamily::kCapsule:
      mesh = Capsule(rng, t);
      break;
    case ObjectFamily::kCone:
      mesh = Cone(rng, t);
      break;
    case ObjectFamily::kTorus:
      mesh = Torus(rng, t);
      break;
    case ObjectFamily::kMug:
      mesh = Mug(rng, t);
      break;
    case ObjectFamily::kBottle:
      mesh = Bottle(rng, t);
      break;
    case ObjectFamily::kBowl:
      mesh = Bowl(rng, t);
      break;
  }
  CentreOnBox(mesh);
  return mesh;
}

}  // namespace

SynthObject MakeObject(ObjectFamily family, std::uint64_t seed) {
  SynthObject object;
  object.family = std::string(ObjectFamilyName(family));
  object.id = object.family + "_" + std::to_string(seed);
  object.mesh = FamilyMesh(family, seed, Tessellation(1.0));
  return object;
}

SynthObject MakeObjectWithFaces(ObjectFamily family, std::uint64_t seed, int target_faces) {
  if (target_faces < kMinTessellatedFaces || target_faces > kMaxTessellatedFaces) {
    throw std::invalid_argument("MakeObjectWithFaces: target_faces " +
                                std::to_string(target_faces) + " is outside [" +
                                std::to_string(kMinTessellatedFaces) + ", " +
                                std::to_string(kMaxTessellatedFaces) + "]");
  }
  // The face count grows about as the scale squared: a few corrections of the scale by
  // sqrt(target / faces) reach the rounding of the step counts; the closest mesh is kept.
  const auto miss = [target_faces](const Mesh& m) {
    return std::abs(m.num_faces() - target_faces);
  };
  double scale = 1.0;
  Mesh best = FamilyMesh(family, seed, Tessellation(scale));
  Mesh mesh = best;
  for (int i = 0; i < 8 && miss(best) > target_faces / 100; ++i) {
    scale *= std::sqrt(static_cast<double>(target_faces) / mesh.num_faces());
    mesh = FamilyMesh(family, seed, Tessellation(scale));
    if (miss(mesh) < miss(best)) best = mesh;
  }
  SynthObject object;
  object.family = std::string(ObjectFamilyName(family));
  object.id = object.family + "_" + std::to_string(seed) + "_" + std::to_string(best.num_faces()) +
              "f";
  object.mesh = std::move(best);
  return object;
}

}  // namespace toch::replay
