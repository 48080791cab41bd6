#include "toch/core/field.h"

#include <cmath>
#include <stdexcept>
#include <string>

namespace toch {
namespace {

Status PositiveFinite(const char* name, double value) {
  if (std::isfinite(value) && value > 0.0) return Status::Ok();
  return ViolatedConstraint(std::string("FieldOptions::") + name, value,
                            std::string(name) + " > 0 and finite");
}

}  // namespace

Status FieldOptions::Validate() const {
  if (Status s = PositiveFinite("max_distance", max_distance); !s.ok()) return s;
  return PositiveFinite("concavity_offset", concavity_offset);
}

int TochField::num_correspondences() const {
  int n = 0;
  for (uint8_t flag : c) n += flag;
  return n;
}

FieldComputer::FieldComputer(const RayDevice& device, const Mesh& object, const Faces& hand_faces,
                             const Points3f& canonical_vertices, const FieldOptions& options)
    : FieldComputer(device, std::make_shared<const RayScene>(device, object), hand_faces,
                    canonical_vertices, options) {}

FieldComputer::FieldComputer(const RayDevice& device, std::shared_ptr<const RayScene> object,
                             const Faces& hand_faces, const Points3f& canonical_vertices,
                             const FieldOptions& options)
    : options_(options),
      object_(std::move(object)),
      hand_(device, Mesh{canonical_vertices, hand_faces}, RayScene::Motion::kDeformable),
      canonical_(canonical_vertices) {
  if (object_ == nullptr) throw std::invalid_argument("FieldComputer: no object scene");
  if (Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
}

TochField FieldComputer::Compute(const Points3f& points, const Points3f& normals,
                                 const Points3f& hand_vertices) {
  if (points.rows() != normals.rows()) {
    throw std::invalid_argument("FieldComputer::Compute: " + std::to_string(points.rows()) +
                                " points but " + std::to_string(normals.rows()) + " normals");
  }
  hand_.UpdateVertices(hand_vertices);
  const Faces& faces = hand_.mesh().faces;
  const auto max_distance = static_cast<float>(options_.max_distance);
  const auto epsilon = static_cast<float>(options_.concavity_offset);

  const Eigen::Index n = points.rows();
  TochField field;
  field.c.assign(static_cast<size_t>(n), 0);
  field.d = Eigen::VectorXf::Zero(n);
  field.y = Points3f::Zero(n, 3);
  for (Eigen::Index i = 0; i < n; ++i) {
    const Vec3f o = points.row(i).transpose();
    const Vec3f normal = normals.row(i).transpose();
    std::optional<RayHit> hit = hand_.FirstHit(o, normal);
    const bool inside = hit && hit->normal.dot(normal) > 0.0f;
    const float s = inside ? -1.0f : 1.0f;
    if (inside) hit = hand_.FirstHit(o, -normal);
    if (!hit || (!inside && hit->t > max_distance)) continue;

    const Vec3f direction = s * normal;
    if (hit->t > epsilon &&
        object_->FirstHit(o + epsilon * direction, direction, 0.0f, hit->t - epsilon)) {
      continue;  // The object itself lies between the point and the hand.
    }
    const float w1 = hit->u, w2 = hit->v, w0 = 1.0f - w1 - w2;
    field.c[i] = 1;
    field.d(i) = s * hit->t;
    field.y.row(i) = w0 * canonical_.row(faces(hit->face, 0)) +
                     w1 * canonical_.row(faces(hit->face, 1)) +
                     w2 * canonical_.row(faces(hit->face, 2));
  }
  return field;
}

}  // namespace toch
