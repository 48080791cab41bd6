#include "toch/core/mesh.h"

#include <algorithm>
#include <utility>
#include <vector>

namespace toch {

bool IsClosedAndOriented(const Mesh& mesh) {
  std::vector<std::pair<int, int>> edges;
  edges.reserve(3 * static_cast<size_t>(mesh.num_faces()));
  for (int f = 0; f < mesh.num_faces(); ++f) {
    for (int e = 0; e < 3; ++e) edges.emplace_back(mesh.faces(f, e), mesh.faces(f, (e + 1) % 3));
  }
  std::sort(edges.begin(), edges.end());
  if (std::adjacent_find(edges.begin(), edges.end()) != edges.end()) return false;
  for (const auto& [a, b] : edges) {
    if (!std::binary_search(edges.begin(), edges.end(), std::make_pair(b, a))) return false;
  }
  return !edges.empty();
}

double SignedVolume(const Mesh& mesh) {
  double volume = 0.0;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const Eigen::Vector3d a = mesh.vertices.row(mesh.faces(f, 0)).cast<double>();
    const Eigen::Vector3d b = mesh.vertices.row(mesh.faces(f, 1)).cast<double>();
    const Eigen::Vector3d c = mesh.vertices.row(mesh.faces(f, 2)).cast<double>();
    volume += a.dot(b.cross(c)) / 6.0;
  }
  return volume;
}

}  // namespace toch
