#include "toch/replay/hand_anatomy.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace toch::replay {
namespace {

/// Pads and the palm's palmar surface: within 60° of the palmar direction.
constexpr double kPadCosine = 0.5;

/// `points` and the normalised midpoints of its pairs closer than `1.01 · edge`.
std::vector<Vec3d> Subdivided(const std::vector<Vec3d>& points, double edge) {
  std::vector<Vec3d> out = points;
  for (std::size_t i = 0; i < points.size(); ++i) {
    for (std::size_t j = i + 1; j < points.size(); ++j) {
      if ((points[i] - points[j]).norm() < edge * 1.01) {
        out.push_back((points[i] + points[j]).normalized());
      }
    }
  }
  return out;
}

/// The 162 unit directions of a twice-subdivided icosahedron (neighbours about 17° apart), in
/// antipodal pairs.
std::vector<Vec3d> PolytopeDirections() {
  const double g = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<Vec3d> v = {{-1, g, 0}, {1, g, 0}, {-1, -g, 0}, {1, -g, 0},
                          {0, -1, g}, {0, 1, g}, {0, -1, -g}, {0, 1, -g},
                          {g, 0, -1}, {g, 0, 1}, {-g, 0, -1}, {-g, 0, 1}};
  for (Vec3d& d : v) d.normalize();
  const double edge = (v[0] - v[1]).norm();
  const std::vector<Vec3d> once = Subdivided(v, edge);
  // The once-subdivided edges are about half as long (a little more, on the sphere).
  return Subdivided(once, 0.55 * edge);
}

/// Area-weighted vertex normals of a mesh.
Eigen::MatrixX3d VertexNormals(const Points3f& vertices, const Faces& faces) {
  Eigen::MatrixX3d normals = Eigen::MatrixX3d::Zero(vertices.rows(), 3);
  for (Eigen::Index f = 0; f < faces.rows(); ++f) {
    const Vec3d a = vertices.row(faces(f, 0)).cast<double>().transpose();
    const Vec3d b = vertices.row(faces(f, 1)).cast<double>().transpose();
    const Vec3d c = vertices.row(faces(f, 2)).cast<double>().transpose();
    const Vec3d n = (b - a).cross(c - a);
    for (int k = 0; k < 3; ++k) normals.row(faces(f, k)) += n.transpose();
  }
  for (Eigen::Index v = 0; v < normals.rows(); ++v) normals.row(v).normalize();
  return normals;
}

}  // namespace

Articulation Clamped(Articulation angles) {
  for (int d = 0; d < kNumDigits; ++d) {
    for (int k = 0; k < 3; ++k) {
      const JointRange r = FlexionRange(d, k);
      angles[d].flexion[k] = std::clamp(angles[d].flexion[k], r.min, r.max);
    }
    const JointRange r = AbductionRange(d);
    angles[d].abduction = std::clamp(angles[d].abduction, r.min, r.max);
  }
  return angles;
}

HandAnatomy::HandAnatomy(const HandModel& model)
    : model_(model), axes_(model), directions_(PolytopeDirections()) {
  const HandParams rest;
  const PosedHand posed = model.Pose(rest);

  // Each part's palmar direction at rest: flexion axis × bone.
  std::array<Vec3d, kNumJoints> palmar;
  palmar[kPalmPart] = -Vec3d::UnitY();
  // The keypoint a segment's bone points to: its child joint, or the digit's tip.
  static constexpr std::array<int, kNumDigits> kTipKeypoint = {17, 18, 20, 19, 16};
  for (int d = 0; d < kNumDigits; ++d) {
    for (int k = 0; k < 3; ++k) {
      const int j = JointOf(d, k);
      const int end = k < 2 ? j + 1 : kTipKeypoint[static_cast<std::size_t>(d)];
      const Vec3d bone = (posed.keypoints.row(end) - posed.keypoints.row(j)).transpose();
      palmar[static_cast<std::size_t>(j)] = axes_.flexion(d, k).cross(bone).normalized();
    }
  }

  const HandModelData& data = model.data();
  const Eigen::MatrixX3d normals = VertexNormals(data.v_template, data.faces);
  part_of_.resize(static_cast<std::size_t>(model.num_vertices()));
  palmar_cosine_.resize(part_of_.size());
  for (int v = 0; v < model.num_vertices(); ++v) {
    Eigen::Index joint = 0;
    data.weights.row(v).maxCoeff(&joint);
    const auto part = static_cast<std::size_t>(joint);
    part_of_[static_cast<std::size_t>(v)] = static_cast<int>(joint);
    parts_[part].push_back(v);
    const double cosine = normals.row(v).dot(palmar[part].transpose());
    palmar_cosine_[static_cast<std::size_t>(v)] = cosine;
    if (cosine >= kPadCosine) {
      pads_[part].push_back(v);
      if (joint == kPalmPart || joint == JointOf(kThumb, 0)) palm_surface_.push_back(v);
    }
  }
}

void HandAnatomy::SetArticulation(const Articulation& angles, HandParams& params) const {
  for (int d = 0; d < kNumDigits; ++d) {
    for (int k = 0; k < 3; ++k) {
      Vec3d aa = angles[static_cast<std::size_t>(d)].flexion[static_cast<std::size_t>(k)] *
                 axes_.flexion(d, k);
      if (k == 0) aa += angles[static_cast<std::size_t>(d)].abduction * axes_.abduction(d);
      for (int a = 0; a < 3; ++a)
        params.pose[static_cast<std::size_t>(3 * JointOf(d, k) + a)] = aa[a];
    }
  }
}

bool HandAnatomy::Adjacent(int a, int b) const {
  const auto& parents = model_.data().parents;
  const int thumb_proximal = JointOf(kThumb, 1);
  return a == b || parents[static_cast<std::size_t>(a)] == b ||
         parents[static_cast<std::size_t>(b)] == a || (a == kPalmPart && b == thumb_proximal) ||
         (b == kPalmPart && a == thumb_proximal);
}

SelfPenetration HandAnatomy::Measure(const Points3f& vertices) const {
  std::vector<int> all(kNumJoints);
  for (int p = 0; p < kNumJoints; ++p) all[static_cast<std::size_t>(p)] = p;
  return MeasureParts(vertices, all, nullptr);
}

std::array<double, kNumJoints> HandAnatomy::PartDepths(const Points3f& vertices,
                                                       const std::vector<int>& parts) const {
  std::array<double, kNumJoints> depths{};
  MeasureParts(vertices, parts, &depths);
  return depths;
}

double HandAnatomy::Depth(const Points3f& vertices, int v, int part) const {
  return Depths(vertices, {v}, part).front();
}

std::vector<double> HandAnatomy::Depths(const Points3f& vertices, const std::vector<int>& query,
                                        int part) const {
  std::vector<double> support(directions_.size(), -std::numeric_limits<double>::infinity());
  for (int u : parts_[static_cast<std::size_t>(part)]) {
    const Vec3d x = vertices.row(u).cast<double>().transpose();
    for (std::size_t d = 0; d < directions_.size(); ++d) {
      support[d] = std::max(support[d], directions_[d].dot(x));
    }
  }
  std::vector<double> depths;
  depths.reserve(query.size());
  for (int v : query) {
    const Vec3d x = vertices.row(v).cast<double>().transpose();
    double depth = std::numeric_limits<double>::infinity();
    for (std::size_t d = 0; d < directions_.size(); ++d) {
      depth = std::min(depth, support[d] - directions_[d].dot(x));
    }
    depths.push_back(depth);
  }
  return depths;
}

SelfPenetration HandAnatomy::MeasureParts(const Points3f& vertices, const std::vector<int>& parts,
                                          std::array<double, kNumJoints>* depths) const {
  const std::size_t num_directions = directions_.size();
  std::array<std::vector<double>, kNumJoints> support;
  std::array<Vec3d, kNumJoints> centre;
  std::array<double, kNumJoints> radius{};
  for (int p = 0; p < kNumJoints; ++p) {
    const auto& part = parts_[static_cast<std::size_t>(p)];
    auto& h = support[static_cast<std::size_t>(p)];
    h.assign(num_directions, -std::numeric_limits<double>::infinity());
    Vec3d c = Vec3d::Zero();
    for (int v : part) {
      const Vec3d x = vertices.row(v).cast<double>().transpose();
      c += x;
      for (std::size_t d = 0; d < num_directions; ++d) h[d] = std::max(h[d], directions_[d].dot(x));
    }
    c /= static_cast<double>(std::max<std::size_t>(1, part.size()));
    double r = 0.0;
    for (int v : part) r = std::max(r, (vertices.row(v).cast<double>().transpose() - c).norm());
    centre[static_cast<std::size_t>(p)] = c;
    radius[static_cast<std::size_t>(p)] = r;
  }
  SelfPenetration out;
  for (int own : parts) {
    for (int v : parts_[static_cast<std::size_t>(own)]) {
      const Vec3d x = vertices.row(v).cast<double>().transpose();
      bool inside_any = false;
      for (int p = 0; p < kNumJoints; ++p) {
        if (Adjacent(own, p) || parts_[static_cast<std::size_t>(p)].empty()) continue;
        if ((x - centre[static_cast<std::size_t>(p)]).norm() >
            radius[static_cast<std::size_t>(p)]) {
          continue;
        }
        double depth = std::numeric_limits<double>::infinity();
        const auto& h = support[static_cast<std::size_t>(p)];
        for (std::size_t d = 0; d < num_directions && depth > 0.0; ++d) {
          depth = std::min(depth, h[d] - directions_[d].dot(x));
        }
        if (depth <= 0.0) continue;
        inside_any = true;
        if (depths) {
          (*depths)[static_cast<std::size_t>(own)] =
              std::max((*depths)[static_cast<std::size_t>(own)], depth);
        }
        if (depth > out.max_depth_m) {
          out.max_depth_m = depth;
          out.vertex = v;
          out.part = p;
        }
      }
      if (inside_any) ++out.num_vertices;
    }
  }
  return out;
}

}  // namespace toch::replay
