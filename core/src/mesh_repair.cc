#include "toch/core/mesh_repair.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <tuple>
#include <unordered_map>
#include <utility>
#include <vector>

#include "toch/core/sampling.h"
#include "toch/core/status.h"

namespace toch {
namespace {

constexpr double kPi = 3.14159265358979323846;

Vec3d Vertex(const Mesh& mesh, int index) {
  return mesh.vertices.row(index).cast<double>().transpose();
}

void Flip(Mesh& mesh, int f) { std::swap(mesh.faces(f, 1), mesh.faces(f, 2)); }

void CheckInput(const Mesh& mesh, const MeshRepairOptions& options) {
  if (options.max_hole_edges < 0) {
    throw std::invalid_argument(ViolatedConstraint("MeshRepairOptions::max_hole_edges",
                                                   options.max_hole_edges, "max_hole_edges >= 0")
                                    .message());
  }
  if (options.num_volume_probes <= 0) {
    throw std::invalid_argument(ViolatedConstraint("MeshRepairOptions::num_volume_probes",
                                                   options.num_volume_probes,
                                                   "num_volume_probes > 0")
                                    .message());
  }
  if (!(options.min_enclosed_fraction > 0.0 && options.min_enclosed_fraction <= 1.0)) {
    throw std::invalid_argument(ViolatedConstraint("MeshRepairOptions::min_enclosed_fraction",
                                                   options.min_enclosed_fraction,
                                                   "0 < min_enclosed_fraction <= 1")
                                    .message());
  }
  if (!mesh.vertices.allFinite()) {
    throw std::invalid_argument("RepairMesh: the mesh has a non-finite vertex");
  }
  if (mesh.num_faces() > 0 &&
      (mesh.faces.minCoeff() < 0 || mesh.faces.maxCoeff() >= mesh.num_vertices())) {
    throw std::invalid_argument("RepairMesh: a face index is outside [0, " +
                                std::to_string(mesh.num_vertices()) + ")");
  }
}

/// Keeps the faces with `keep[f]`, in their order.
void KeepFaces(Mesh& mesh, const std::vector<bool>& keep) {
  Faces kept(mesh.num_faces(), 3);
  int n = 0;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    if (keep[f]) kept.row(n++) = mesh.faces.row(f);
  }
  kept.conservativeResize(n, 3);
  mesh.faces = std::move(kept);
}

/// Step 1: of the triangles on one vertex triple, those wound one way cancel those wound the other
/// way in pairs (a zero-volume pair); of the rest, the first is kept. Returns the faces removed.
int RemoveDuplicates(Mesh& mesh) {
  // Key: the sorted triple; value: the faces on it, with +1 or -1 for the winding's parity.
  struct TripleHash {
    size_t operator()(const std::array<int, 3>& t) const {
      return (static_cast<size_t>(t[0]) * 73856093u) ^ (static_cast<size_t>(t[1]) * 19349663u) ^
             (static_cast<size_t>(t[2]) * 83492791u);
    }
  };
  std::unordered_map<std::array<int, 3>, std::vector<std::pair<int, int>>, TripleHash> triples;
  triples.reserve(static_cast<size_t>(mesh.num_faces()));
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const int a = mesh.faces(f, 0), b = mesh.faces(f, 1), c = mesh.faces(f, 2);
    std::array<int, 3> key = {a, b, c};
    std::sort(key.begin(), key.end());
    const bool even = (a < b && b < c) || (b < c && c < a) || (c < a && a < b);
    triples[key].emplace_back(f, even ? 1 : -1);
  }
  std::vector<bool> keep(static_cast<size_t>(mesh.num_faces()), true);
  int removed = 0;
  for (const auto& [key, faces] : triples) {
    if (faces.size() < 2) continue;
    int balance = 0;
    for (const auto& [f, parity] : faces) balance += parity;
    const int survivor_parity = balance > 0 ? 1 : balance < 0 ? -1 : 0;
    bool kept_one = false;
    for (const auto& [f, parity] : faces) {
      if (survivor_parity != 0 && parity == survivor_parity && !kept_one) {
        kept_one = true;
        continue;
      }
      keep[f] = false;
      ++removed;
    }
  }
  if (removed > 0) KeepFaces(mesh, keep);
  return removed;
}

/// One use of an undirected edge `(lo, hi)` by a face, `forward` when the face runs `lo -> hi`.
struct EdgeUse {
  int lo;
  int hi;
  int face;
  bool forward;
};

std::vector<EdgeUse> SortedEdgeUses(const Mesh& mesh) {
  std::vector<EdgeUse> uses;
  uses.reserve(3 * static_cast<size_t>(mesh.num_faces()));
  for (int f = 0; f < mesh.num_faces(); ++f) {
    for (int e = 0; e < 3; ++e) {
      const int a = mesh.faces(f, e), b = mesh.faces(f, (e + 1) % 3);
      uses.push_back({std::min(a, b), std::max(a, b), f, a < b});
    }
  }
  std::sort(uses.begin(), uses.end(), [](const EdgeUse& x, const EdgeUse& y) {
    return std::tie(x.lo, x.hi, x.face) < std::tie(y.lo, y.hi, y.face);
  });
  return uses;
}

/// Calls `visit(begin, end)` for each run of uses of one undirected edge.
template <typename Visit>
void ForEachEdge(const std::vector<EdgeUse>& uses, Visit visit) {
  for (size_t begin = 0; begin < uses.size();) {
    size_t end = begin + 1;
    while (end < uses.size() && uses[end].lo == uses[begin].lo && uses[end].hi == uses[begin].hi) {
      ++end;
    }
    visit(begin, end);
    begin = end;
  }
}

/// Step 2a: orients each connected part (faces joined across edges of exactly two faces)
/// consistently with its first face. Returns the part of each face.
std::vector<int> OrientConsistently(Mesh& mesh) {
  const int num_faces = mesh.num_faces();
  // Neighbours across two-face edges, and whether the two faces run the edge the same way (then
  // one of them is wound against the other).
  std::vector<std::vector<std::pair<int, bool>>> neighbours(static_cast<size_t>(num_faces));
  const std::vector<EdgeUse> uses = SortedEdgeUses(mesh);
  ForEachEdge(uses, [&](size_t begin, size_t end) {
    if (end - begin != 2) return;
    const EdgeUse& x = uses[begin];
    const EdgeUse& y = uses[begin + 1];
    if (x.face == y.face) return;
    const bool same = x.forward == y.forward;
    neighbours[x.face].emplace_back(y.face, same);
    neighbours[y.face].emplace_back(x.face, same);
  });
  std::vector<int> part(static_cast<size_t>(num_faces), -1);
  std::vector<bool> flip(static_cast<size_t>(num_faces), false);
  std::vector<int> queue;
  int num_parts = 0;
  for (int seed = 0; seed < num_faces; ++seed) {
    if (part[seed] >= 0) continue;
    part[seed] = num_parts;
    queue.assign(1, seed);
    while (!queue.empty()) {
      const int f = queue.back();
      queue.pop_back();
      for (const auto& [g, same] : neighbours[f]) {
        if (part[g] >= 0) continue;  // A conflict (a non-orientable part) keeps the first choice.
        part[g] = num_parts;
        flip[g] = flip[f] != same;
        queue.push_back(g);
      }
    }
    ++num_parts;
  }
  for (int f = 0; f < num_faces; ++f) {
    if (flip[f]) Flip(mesh, f);
  }
  return part;
}

/// Step 3: closes each hole whose rim is a simple loop of at most `max_edges` edges with a fan
/// around the rim's centroid; the fan takes the part of the rim's faces. Returns the holes closed
/// and appends the fans' parts to `part`.
int FillHoles(Mesh& mesh, int max_edges, std::vector<int>& part, int* faces_added) {
  *faces_added = 0;
  if (max_edges == 0) return 0;
  // The boundary half-edges, as their single face runs them, keyed by their start.
  std::unordered_map<int, std::pair<int, int>> next;  // start -> (end, face)
  std::unordered_map<int, int> starts;                // start -> number of boundary half-edges
  const std::vector<EdgeUse> uses = SortedEdgeUses(mesh);
  ForEachEdge(uses, [&](size_t begin, size_t end) {
    if (end - begin != 1) return;
    const EdgeUse& u = uses[begin];
    const int from = u.forward ? u.lo : u.hi;
    const int to = u.forward ? u.hi : u.lo;
    next[from] = {to, u.face};
    ++starts[from];
  });
  std::vector<int> rim_starts;
  for (const auto& [from, count] : starts) rim_starts.push_back(from);
  std::sort(rim_starts.begin(), rim_starts.end());
  std::unordered_map<int, bool> visited;
  std::vector<std::array<int, 3>> fans;
  std::vector<int> fan_parts;
  std::vector<Vec3d> centres;
  int holes = 0;
  for (const int start : rim_starts) {
    if (visited[start]) continue;
    std::vector<int> loop;
    bool simple = true;
    int v = start;
    while (true) {
      visited[v] = true;
      loop.push_back(v);
      if (starts[v] != 1) simple = false;  // Two rims meet at `v`: not a simple loop.
      const auto it = next.find(v);
      if (it == next.end()) {
        simple = false;
        break;
      }
      v = it->second.first;
      if (v == start) break;
      if (visited[v] || static_cast<int>(loop.size()) > max_edges) {
        simple = false;
        break;
      }
    }
    if (!simple || static_cast<int>(loop.size()) < 3 || static_cast<int>(loop.size()) > max_edges) {
      continue;
    }
    Vec3d centre = Vec3d::Zero();
    for (const int w : loop) centre += Vertex(mesh, w);
    centre /= static_cast<double>(loop.size());
    const int centre_index = mesh.num_vertices() + static_cast<int>(centres.size());
    centres.push_back(centre);
    const int rim_part = part[next[loop.front()].second];
    for (size_t i = 0; i < loop.size(); ++i) {
      // The rim's face runs a -> b, so the fan's triangle runs b -> a.
      const int a = loop[i], b = loop[(i + 1) % loop.size()];
      fans.push_back({b, a, centre_index});
      fan_parts.push_back(rim_part);
    }
    ++holes;
  }
  if (holes == 0) return 0;
  const int old_vertices = mesh.num_vertices(), old_faces = mesh.num_faces();
  mesh.vertices.conservativeResize(old_vertices + static_cast<int>(centres.size()), 3);
  for (size_t i = 0; i < centres.size(); ++i) {
    mesh.vertices.row(old_vertices + static_cast<int>(i)) = centres[i].cast<float>().transpose();
  }
  mesh.faces.conservativeResize(old_faces + static_cast<int>(fans.size()), 3);
  for (size_t i = 0; i < fans.size(); ++i) {
    const int f = old_faces + static_cast<int>(i);
    mesh.faces.row(f) << fans[i][0], fans[i][1], fans[i][2];
  }
  part.insert(part.end(), fan_parts.begin(), fan_parts.end());
  *faces_added = static_cast<int>(fans.size());
  return holes;
}

/// Step 2b: reverses every part whose signed volume is negative, so that each faces outwards.
void OrientOutwards(Mesh& mesh, const std::vector<int>& part) {
  const int num_parts = part.empty() ? 0 : *std::max_element(part.begin(), part.end()) + 1;
  std::vector<double> volume(static_cast<size_t>(num_parts), 0.0);
  // About the mesh's centroid, so that the volume of an open part depends less on the origin.
  const Vec3d centre = mesh.vertices.cast<double>().colwise().mean().transpose();
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const Vec3d a = Vertex(mesh, mesh.faces(f, 0)) - centre;
    const Vec3d b = Vertex(mesh, mesh.faces(f, 1)) - centre;
    const Vec3d c = Vertex(mesh, mesh.faces(f, 2)) - centre;
    volume[part[f]] += a.dot(b.cross(c));
  }
  for (int f = 0; f < mesh.num_faces(); ++f) {
    if (volume[part[f]] < 0.0) Flip(mesh, f);
  }
}

void CountDefects(const Mesh& mesh, MeshRepairReport& report) {
  const std::vector<EdgeUse> uses = SortedEdgeUses(mesh);
  ForEachEdge(uses, [&](size_t begin, size_t end) {
    if (end - begin == 1) ++report.boundary_edges;
    if (end - begin > 2) ++report.non_manifold_edges;
  });
  report.closed_and_oriented = IsClosedAndOriented(mesh);
}

std::string Plural(int n, const char* one, const char* many) {
  return std::to_string(n) + " " + (n == 1 ? one : many);
}

}  // namespace

double WindingNumber(const Mesh& mesh, const Vec3d& point) {
  double solid_angle = 0.0;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const Vec3d a = Vertex(mesh, mesh.faces(f, 0)) - point;
    const Vec3d b = Vertex(mesh, mesh.faces(f, 1)) - point;
    const Vec3d c = Vertex(mesh, mesh.faces(f, 2)) - point;
    const double la = a.norm(), lb = b.norm(), lc = c.norm();
    const double numerator = a.dot(b.cross(c));
    const double denominator = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
    solid_angle += 2.0 * std::atan2(numerator, denominator);
  }
  return solid_angle / (4.0 * kPi);
}

std::string MeshRepairReport::Summary() const {
  std::vector<std::string> done;
  if (duplicate_faces_removed > 0) {
    done.push_back("removed " +
                   Plural(duplicate_faces_removed, "duplicated face", "duplicated faces"));
  }
  if (faces_flipped > 0) done.push_back("reversed " + Plural(faces_flipped, "face", "faces"));
  if (holes_filled > 0) {
    done.push_back("closed " + Plural(holes_filled, "hole", "holes") + " with " +
                   Plural(faces_added, "face", "faces"));
  }
  std::vector<std::string> left;
  if (boundary_edges > 0) {
    left.push_back(Plural(boundary_edges, "open edge", "open edges") +
                   " (holes too large or "
                   "not simple to close)");
  }
  if (non_manifold_edges > 0) {
    left.push_back(Plural(non_manifold_edges, "non-manifold edge", "non-manifold edges"));
  }
  std::string text;
  for (size_t i = 0; i < done.size(); ++i) text += (i == 0 ? "" : ", ") + done[i];
  if (text.empty()) {
    text = closed_and_oriented ? "closed and consistently oriented" : "nothing to repair";
  }
  if (!left.empty()) {
    text += "; left: ";
    for (size_t i = 0; i < left.size(); ++i) text += (i == 0 ? "" : ", ") + left[i];
  }
  return text;
}

MeshRepairReport RepairMesh(Mesh& mesh, const MeshRepairOptions& options) {
  CheckInput(mesh, options);
  MeshRepairReport report;
  report.duplicate_faces_removed = RemoveDuplicates(mesh);
  const Faces before = mesh.faces;
  std::vector<int> part = OrientConsistently(mesh);
  report.holes_filled = FillHoles(mesh, options.max_hole_edges, part, &report.faces_added);
  OrientOutwards(mesh, part);
  for (int f = 0; f < before.rows(); ++f) {
    // A reversed face has its corners 1 and 2 exchanged (`Flip`); corner 0 stays.
    if (mesh.faces(f, 1) != before(f, 1)) ++report.faces_flipped;
  }
  CountDefects(mesh, report);
  return report;
}

MeshRepairReport PrepareObjectMesh(Mesh& mesh, const std::string& name,
                                   const MeshRepairOptions& options) {
  if (mesh.num_faces() == 0) {
    throw std::invalid_argument(name +
                                ": the mesh has no faces; give a triangle mesh of the "
                                "object's surface");
  }
  const MeshRepairReport report = RepairMesh(mesh, options);
  const Eigen::RowVector3f extent =
      mesh.vertices.colwise().maxCoeff() - mesh.vertices.colwise().minCoeff();
  const double diagonal = extent.cast<double>().norm();
  if (!(SignedVolume(mesh) > 0.0) || !(diagonal > 0.0)) {
    throw std::invalid_argument(
        name + ": the mesh encloses no volume (" + report.Summary() +
        "); TOCH needs the closed surface of a solid object: close the scan's holes or export it "
        "as a watertight mesh");
  }
  // The winding number just inside the surface: about 1 for a surface that encloses a volume,
  // about 1/2 beside a single sheet.
  const SurfaceSamples probes = SampleSurface(mesh, options.num_volume_probes, options.probe_seed);
  const double depth = options.probe_depth_fraction * diagonal;
  int enclosed = 0;
  for (int i = 0; i < probes.size(); ++i) {
    const Vec3d inside = probes.points.row(i).cast<double>().transpose() -
                         depth * probes.normals.row(i).cast<double>().transpose();
    if (WindingNumber(mesh, inside) > 0.5) ++enclosed;
  }
  const double fraction = static_cast<double>(enclosed) / probes.size();
  if (fraction < options.min_enclosed_fraction) {
    throw std::invalid_argument(
        name + ": the mesh encloses no volume: only " + std::to_string(enclosed) + " of " +
        std::to_string(probes.size()) +
        " points just inside its surface are enclosed by it (winding number above 1/2) after the "
        "repair (" +
        report.Summary() +
        "). It is a sheet or an open shell; TOCH needs the closed surface of a solid object: "
        "close the scan's holes or export it as a watertight mesh");
  }
  if (report.boundary_edges > 0) {
    spdlog::warn(
        "{}: {}. Inside tests (the fit's penetration term, the intersection metrics) are "
        "unreliable near the open edges: close the holes for exact results",
        name, report.Summary());
  } else if (report.changed()) {
    spdlog::info("{}: repaired the mesh: {}", name, report.Summary());
  } else if (!report.closed_and_oriented) {
    spdlog::info("{}: the mesh is used as it is: {}", name, report.Summary());
  }
  if (extent.maxCoeff() > options.millimetre_extent_m) {
    spdlog::warn(
        "{}: the mesh is {:.4g} units across, over {} m: it looks like millimetres (or "
        "centimetres). toch works in metres: scale the mesh (by 0.001 from millimetres)",
        name, extent.maxCoeff(), options.millimetre_extent_m);
  }
  return report;
}

Mesh ReadObjectMesh(const std::filesystem::path& path) {
  Mesh mesh = ReadMesh(path);
  PrepareObjectMesh(mesh, path.string());
  return mesh;
}

}  // namespace toch
