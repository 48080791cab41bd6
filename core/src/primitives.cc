#include "toch/core/primitives.h"

#include <cmath>
#include <stdexcept>
#include <vector>

namespace toch {
namespace {

constexpr float kPi = 3.14159265358979323846f;

Mesh FromLists(const std::vector<Vec3f>& vertices, const std::vector<Eigen::Vector3i>& faces) {
  Mesh mesh;
  mesh.vertices.resize(static_cast<Eigen::Index>(vertices.size()), 3);
  mesh.faces.resize(static_cast<Eigen::Index>(faces.size()), 3);
  for (size_t i = 0; i < vertices.size(); ++i) mesh.vertices.row(i) = vertices[i].transpose();
  for (size_t i = 0; i < faces.size(); ++i) mesh.faces.row(i) = faces[i].transpose();
  return mesh;
}

}  // namespace

Mesh MakeSphere(float radius, int rings, int segments) {
  if (rings < 2 || segments < 3)
    throw std::invalid_argument("MakeSphere: rings < 2 or segments < 3");
  std::vector<Vec3f> v;
  v.emplace_back(0.0f, 0.0f, radius);
  for (int r = 1; r < rings; ++r) {
    const float theta = kPi * static_cast<float>(r) / static_cast<float>(rings);
    for (int s = 0; s < segments; ++s) {
      const float phi = 2.0f * kPi * static_cast<float>(s) / static_cast<float>(segments);
      v.emplace_back(radius * std::sin(theta) * std::cos(phi),
                     radius * std::sin(theta) * std::sin(phi), radius * std::cos(theta));
    }
  }
  v.emplace_back(0.0f, 0.0f, -radius);
  const int south = static_cast<int>(v.size()) - 1;
  auto ring = [segments](int r, int s) { return 1 + (r - 1) * segments + (s % segments); };
  std::vector<Eigen::Vector3i> f;
  for (int s = 0; s < segments; ++s) f.emplace_back(0, ring(1, s), ring(1, s + 1));
  for (int r = 1; r + 1 < rings; ++r) {
    for (int s = 0; s < segments; ++s) {
      f.emplace_back(ring(r, s), ring(r + 1, s), ring(r + 1, s + 1));
      f.emplace_back(ring(r, s), ring(r + 1, s + 1), ring(r, s + 1));
    }
  }
  for (int s = 0; s < segments; ++s)
    f.emplace_back(south, ring(rings - 1, s + 1), ring(rings - 1, s));
  return FromLists(v, f);
}

Mesh MakeBox(const Vec3f& h) {
  std::vector<Vec3f> v;
  for (int i = 0; i < 8; ++i) {
    v.emplace_back((i & 1) ? h.x() : -h.x(), (i & 2) ? h.y() : -h.y(), (i & 4) ? h.z() : -h.z());
  }
  // Each face as a quad (a, b, c, d), counter-clockwise seen from outside.
  const int quads[6][4] = {{0, 4, 6, 2}, {1, 3, 7, 5}, {0, 1, 5, 4},
                           {2, 6, 7, 3}, {0, 2, 3, 1}, {4, 5, 7, 6}};
  std::vector<Eigen::Vector3i> f;
  for (const auto& q : quads) {
    f.emplace_back(q[0], q[1], q[2]);
    f.emplace_back(q[0], q[2], q[3]);
  }
  return FromLists(v, f);
}

Mesh MakeTorus(float major_radius, float minor_radius, int major_segments, int minor_segments) {
  if (major_segments < 3 || minor_segments < 3) {
    throw std::invalid_argument("MakeTorus: fewer than 3 segments");
  }
  std::vector<Vec3f> v;
  for (int i = 0; i < major_segments; ++i) {
    const float u = 2.0f * kPi * static_cast<float>(i) / static_cast<float>(major_segments);
    for (int j = 0; j < minor_segments; ++j) {
      const float w = 2.0f * kPi * static_cast<float>(j) / static_cast<float>(minor_segments);
      const float rho = major_radius + minor_radius * std::cos(w);
      v.emplace_back(rho * std::cos(u), rho * std::sin(u), minor_radius * std::sin(w));
    }
  }
  auto at = [&](int i, int j) {
    return (i % major_segments) * minor_segments + (j % minor_segments);
  };
  std::vector<Eigen::Vector3i> f;
  for (int i = 0; i < major_segments; ++i) {
    for (int j = 0; j < minor_segments; ++j) {
      f.emplace_back(at(i, j), at(i + 1, j), at(i + 1, j + 1));
      f.emplace_back(at(i, j), at(i + 1, j + 1), at(i, j + 1));
    }
  }
  return FromLists(v, f);
}

}  // namespace toch
