#include "toch/core/sampling.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <stdexcept>

namespace toch {
namespace {

/// A uniform double in [0, 1) from the top 53 bits of one draw.
double Uniform01(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

}  // namespace

SurfaceSamples SampleSurface(const Mesh& mesh, int num_points, uint64_t seed) {
  if (num_points < 0) throw std::invalid_argument("SampleSurface: num_points < 0");
  std::vector<double> cumulative(static_cast<size_t>(mesh.num_faces()));
  std::vector<Eigen::Vector3d> normals(cumulative.size());
  double total = 0.0;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const Eigen::Vector3d a = mesh.vertices.row(mesh.faces(f, 0)).cast<double>();
    const Eigen::Vector3d b = mesh.vertices.row(mesh.faces(f, 1)).cast<double>();
    const Eigen::Vector3d c = mesh.vertices.row(mesh.faces(f, 2)).cast<double>();
    const Eigen::Vector3d n = (b - a).cross(c - a);
    const double norm = n.norm();
    total += 0.5 * norm;
    cumulative[f] = total;
    normals[f] = norm > 0.0 ? Eigen::Vector3d(n / norm) : Eigen::Vector3d::Zero();
  }
  if (num_points > 0 && !(total > 0.0)) {
    throw std::invalid_argument("SampleSurface: the mesh has no area to sample");
  }

  std::mt19937_64 rng(seed);
  SurfaceSamples out;
  out.points.resize(num_points, 3);
  out.normals.resize(num_points, 3);
  out.faces.resize(static_cast<size_t>(num_points));
  for (int i = 0; i < num_points; ++i) {
    const double r = Uniform01(rng) * total;
    const auto it = std::upper_bound(cumulative.begin(), cumulative.end(), r);
    const int f =
        static_cast<int>(std::min<std::ptrdiff_t>(it - cumulative.begin(), mesh.num_faces() - 1));
    // Uniform on the triangle: fold the unit square's upper half back onto the lower one.
    double s = Uniform01(rng), t = Uniform01(rng);
    if (s + t > 1.0) s = 1.0 - s, t = 1.0 - t;
    // The corners in index order, not winding order: a mesh and its mirror image (whose winding
    // is reversed) then get mirrored samples.
    std::array<int, 3> corner = {mesh.faces(f, 0), mesh.faces(f, 1), mesh.faces(f, 2)};
    std::sort(corner.begin(), corner.end());
    const Eigen::Vector3d a = mesh.vertices.row(corner[0]).cast<double>();
    const Eigen::Vector3d b = mesh.vertices.row(corner[1]).cast<double>();
    const Eigen::Vector3d c = mesh.vertices.row(corner[2]).cast<double>();
    out.points.row(i) = (a + s * (b - a) + t * (c - a)).cast<float>().transpose();
    out.normals.row(i) = normals[f].cast<float>().transpose();
    out.faces[i] = f;
  }
  return out;
}

}  // namespace toch
