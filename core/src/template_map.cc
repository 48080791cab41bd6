#include "toch/core/template_map.h"

#include <Eigen/Geometry>

#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <stdexcept>

namespace toch {
namespace {

/// The tip keypoint (16 + digit, digits in the order thumb, index, middle, ring, pinky) of each
/// digit's base joint in MANO's order: 1 index, 4 middle, 7 pinky, 10 ring, 13 thumb.
int TipOfBase(int base) {
  switch (base) {
    case 13: return 16;
    case 1: return 17;
    case 4: return 18;
    case 10: return 19;
    case 7: return 20;
    default: throw std::invalid_argument("TemplateMap: joint " + std::to_string(base) +
                                         " is not a digit's base joint in MANO's tree");
  }
}

/// The keypoint each joint's bone points to: its one child joint, or its digit's tip for a
/// distal joint; -1 for the wrist (which has several children).
std::array<int, kNumJoints> BoneEnds(const std::array<int, kNumJoints>& parents) {
  std::array<int, kNumJoints> end{};
  std::array<int, kNumJoints> children{};
  end.fill(-1);
  for (int j = 1; j < kNumJoints; ++j) {
    ++children[parents[j]];
    end[parents[j]] = j;
  }
  end[0] = -1;
  for (int k = 1; k < kNumJoints; ++k) {
    if (children[k] > 1) {
      throw std::invalid_argument("TemplateMap: joint " + std::to_string(k) +
                                  " has several children; expected MANO's tree");
    }
    if (children[k] == 0) {
      int base = k;
      while (parents[base] != 0) base = parents[base];
      end[k] = TipOfBase(base);
    }
  }
  return end;
}

using Keypoints = Eigen::Matrix<double, kNumKeypoints, 3, Eigen::RowMajor>;

Keypoints RestKeypoints(const HandModel& model) { return model.Pose(HandParams{}).keypoints; }

/// The images of `from`'s rest vertices on `to`'s template, aligned by the joints (see the header).
Points3f AlignedVertices(const HandModel& from, const HandModel& to) {
  const Keypoints kf = RestKeypoints(from);
  const Keypoints kt = RestKeypoints(to);
  const Eigen::Matrix4d similarity = Eigen::umeyama(kf.transpose(), kt.transpose(), true);
  const Eigen::Matrix3d sR = similarity.topLeftCorner<3, 3>();
  const double scale = std::cbrt(sR.determinant());
  const Eigen::Matrix3d R = sR / scale;
  const Eigen::Vector3d t = similarity.topRightCorner<3, 1>();
  const auto ends = BoneEnds(from.data().parents);

  // Per bone: x ↦ J'_k + Q_k · stretch_k(s·R·(x − J_k)), stretched along the bone only.
  struct Bone {
    Eigen::Vector3d from_joint, to_joint, axis;
    Eigen::Matrix3d turn;
    double stretch = 1.0;
  };
  std::array<Bone, kNumJoints> bones;
  for (int k = 1; k < kNumJoints; ++k) {
    const Eigen::Vector3d df = scale * R * (kf.row(ends[k]) - kf.row(k)).transpose();
    const Eigen::Vector3d dt = (kt.row(ends[k]) - kt.row(k)).transpose();
    if (df.norm() < 1e-6 || dt.norm() < 1e-6) {
      throw std::invalid_argument("TemplateMap: bone " + std::to_string(k) +
                                  " has zero length in a rest template");
    }
    bones[k].from_joint = kf.row(k).transpose();
    bones[k].to_joint = kt.row(k).transpose();
    bones[k].axis = df.normalized();
    bones[k].turn = Eigen::Quaterniond::FromTwoVectors(df, dt).toRotationMatrix();
    bones[k].stretch = dt.norm() / df.norm();
  }

  const HandModelData& d = from.data();
  Points3f out(d.v_template.rows(), 3);
  for (int v = 0; v < d.v_template.rows(); ++v) {
    const Eigen::Vector3d x = d.v_template.row(v).cast<double>().transpose();
    Eigen::Vector3d image = d.weights(v, 0) * (sR * x + t);
    for (int k = 1; k < kNumJoints; ++k) {
      const double w = d.weights(v, k);
      if (w == 0.0) continue;
      const Bone& b = bones[k];
      const Eigen::Vector3d r = scale * R * (x - b.from_joint);
      const Eigen::Vector3d along = r.dot(b.axis) * b.axis;
      image += w * (b.to_joint + b.turn * (along * b.stretch + (r - along)));
    }
    out.row(v) = image.cast<float>().transpose();
  }
  return out;
}

/// One direction of the map: the source template's scene and the images of its vertices.
struct Direction {
  RayScene source;
  Points3f image;

  Vec3f Map(const Vec3f& point) const {
    const auto closest = source.Closest(point);
    if (!closest) return Vec3f::Constant(std::numeric_limits<float>::quiet_NaN());
    const auto f = source.mesh().faces.row(closest->face);
    const float u = closest->u, v = closest->v;
    return ((1.0f - u - v) * image.row(f(0)) + u * image.row(f(1)) + v * image.row(f(2)))
        .transpose();
  }

  Points3f Map(const Points3f& points) const {
    Points3f out(points.rows(), 3);
    for (int i = 0; i < points.rows(); ++i) out.row(i) = Map(Vec3f(points.row(i).transpose())).transpose();
    return out;
  }
};

/// `from`'s aligned vertices projected onto `to`'s template surface.
Points3f OnSurface(const RayScene& to_scene, const Points3f& aligned) {
  Points3f out(aligned.rows(), 3);
  for (int i = 0; i < aligned.rows(); ++i) {
    const auto closest = to_scene.Closest(aligned.row(i).transpose());
    if (!closest) throw std::invalid_argument("TemplateMap: a template vertex is not finite");
    out.row(i) = closest->point.transpose();
  }
  return out;
}

void Mix(std::uint64_t& hash, const void* data, std::size_t bytes) {
  const auto* p = static_cast<const unsigned char*>(data);
  for (std::size_t i = 0; i < bytes; ++i) {
    hash ^= p[i];
    hash *= 1099511628211ull;
  }
}

}  // namespace

std::string TemplateFingerprint(const HandModel& model) {
  const HandModelData& d = model.data();
  std::uint64_t hash = 14695981039346656037ull;
  const std::int64_t sizes[2] = {d.v_template.rows(), d.faces.rows()};
  Mix(hash, sizes, sizeof(sizes));
  Mix(hash, d.v_template.data(), sizeof(float) * d.v_template.size());
  Mix(hash, d.faces.data(), sizeof(int) * d.faces.size());
  Mix(hash, d.parents.data(), sizeof(int) * d.parents.size());
  char text[32];
  std::snprintf(text, sizeof(text), "fnv1a64:%016llx", static_cast<unsigned long long>(hash));
  return text;
}

struct TemplateMap::Impl {
  Direction forward;
  Direction backward;
};

TemplateMap::TemplateMap(const RayDevice& device, const HandModel& from, const HandModel& to) {
  if (TemplateFingerprint(from) == TemplateFingerprint(to)) return;
  const Mesh from_mesh = from.Template();
  const Mesh to_mesh = to.Template();
  RayScene from_scene(device, from_mesh);
  RayScene to_scene(device, to_mesh);
  Points3f forward_image = OnSurface(to_scene, AlignedVertices(from, to));
  Points3f backward_image = OnSurface(from_scene, AlignedVertices(to, from));
  impl_ = std::make_unique<Impl>(Impl{
      Direction{std::move(from_scene), std::move(forward_image)},
      Direction{std::move(to_scene), std::move(backward_image)}});
  const Points3f there_and_back = Backward(impl_->forward.image);
  round_trip_rms_m_ = std::sqrt(
      static_cast<double>((there_and_back - from_mesh.vertices).rowwise().squaredNorm().mean()));
}

TemplateMap::~TemplateMap() = default;
TemplateMap::TemplateMap(TemplateMap&&) noexcept = default;
TemplateMap& TemplateMap::operator=(TemplateMap&&) noexcept = default;

Points3f TemplateMap::Forward(const Points3f& on_from) const {
  return impl_ ? impl_->forward.Map(on_from) : on_from;
}

Points3f TemplateMap::Backward(const Points3f& on_to) const {
  return impl_ ? impl_->backward.Map(on_to) : on_to;
}

Vec3f TemplateMap::Forward(const Vec3f& on_from) const {
  return impl_ ? impl_->forward.Map(on_from) : on_from;
}

Vec3f TemplateMap::Backward(const Vec3f& on_to) const {
  return impl_ ? impl_->backward.Map(on_to) : on_to;
}

}  // namespace toch
