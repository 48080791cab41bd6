#include "toch/replay/grasp_quality.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "toch/core/hand_model.h"
#include "toch/core/metrics.h"

namespace toch::replay {
namespace {

/// Beyond this distance from the surface, metres, a point whose offset from its closest point
/// makes a cosine above `kFaceSignCosine` with that face's normal (or below its negative) takes
/// the face's side as its sign; nearer, or at an edge, `RayScene::Contains` votes.
constexpr double kFaceSignDistanceM = 0.003;
constexpr double kFaceSignCosine = 0.5;
/// Opposed contacts: normals at more than 120°.
constexpr double kOppositionCosine = -0.5;

/// The object's outward unit normal of face `face`.
Vec3d FaceNormal(const Mesh& mesh, int face) {
  const Vec3d a = mesh.vertices.row(mesh.faces(face, 0)).cast<double>().transpose();
  const Vec3d b = mesh.vertices.row(mesh.faces(face, 1)).cast<double>().transpose();
  const Vec3d c = mesh.vertices.row(mesh.faces(face, 2)).cast<double>().transpose();
  return (b - a).cross(c - a).normalized();
}

bool RequiredContacts(const GraspQuality& q, GraspType type) {
  const auto seg = [&](int d, int k) { return q.touches[static_cast<std::size_t>(JointOf(d, k))]; };
  const auto digit = [&](int d) { return seg(d, 0) || seg(d, 1) || seg(d, 2); };
  const auto thumb_tip = [&] { return seg(kThumb, 2) || seg(kThumb, 1); };
  int finger_segments = 0;
  int hooking_fingers = 0;
  for (int d = 0; d < kThumb; ++d) {
    const int n = static_cast<int>(seg(d, 0)) + seg(d, 1) + seg(d, 2);
    finger_segments += n;
    if (n >= 2 && (seg(d, 1) || seg(d, 2))) ++hooking_fingers;
  }
  constexpr int kIndex = 0, kMiddle = 1;
  switch (type) {
    case GraspType::kLargeWrap:
    case GraspType::kMediumWrap:
    case GraspType::kPowerSphere:
      return q.palm_contact && digit(kThumb) && finger_segments >= 3;
    case GraspType::kPrecisionTripod:
      return thumb_tip() && seg(kIndex, 2) && seg(kMiddle, 2) && q.thumb_opposition;
    case GraspType::kPinch:
      return thumb_tip() && seg(kIndex, 2) && q.thumb_opposition;
    case GraspType::kLateral:
      return thumb_tip() && (seg(kIndex, 1) || seg(kIndex, 0));
    case GraspType::kHook:
      return hooking_fingers >= 2;
    case GraspType::kPalmSupport:
      return q.palm_contact;
  }
  return false;
}

}  // namespace

Status GraspQualityOptions::Validate() const {
  if (!(contact_distance_m > 0.0 && contact_distance_m <= 0.01)) {
    return ViolatedConstraint("GraspQualityOptions::contact_distance_m", contact_distance_m,
                              "in (0, 0.01]");
  }
  if (!(max_contacts_per_part >= 1 && max_contacts_per_part <= 64)) {
    return ViolatedConstraint("GraspQualityOptions::max_contacts_per_part", max_contacts_per_part,
                              "in [1, 64]");
  }
  if (!(max_penetration_m >= 0.0 && max_penetration_m <= 0.01)) {
    return ViolatedConstraint("GraspQualityOptions::max_penetration_m", max_penetration_m,
                              "in [0, 0.01]");
  }
  if (!(max_self_penetration_m >= 0.0 && max_self_penetration_m <= 0.01)) {
    return ViolatedConstraint("GraspQualityOptions::max_self_penetration_m", max_self_penetration_m,
                              "in [0, 0.01]");
  }
  return force_closure.Validate();
}

double SignedDistance(const RayScene& scene, const Vec3f& p, float max_distance_m) {
  const auto closest = scene.Closest(p, max_distance_m);
  if (!closest) return std::numeric_limits<double>::infinity();
  const double d = closest->distance;
  if (d > kFaceSignDistanceM) {
    // Clearly off a face: the side of its plane decides, without the three rays.
    const double side =
        (p - closest->point).cast<double>().dot(FaceNormal(scene.mesh(), closest->face)) / d;
    if (side > kFaceSignCosine) return d;
    if (side < -kFaceSignCosine) return -d;
  }
  return scene.Contains(p) ? -d : d;
}

GraspQuality EvaluateGrasp(const HandAnatomy& anatomy, const HandParams& hand,
                           const RayScene& object, const RayDevice& device, GraspType type,
                           const GraspQualityOptions& options) {
  const HandModel& model = anatomy.model();
  const Mesh hand_mesh = model.PosedMesh(hand);
  const Points3f& vertices = hand_mesh.vertices;
  const Mesh& object_mesh = object.mesh();
  GraspQuality q;

  // Touching vertices by part, with their closest surface points.
  struct Touch {
    int vertex;
    Vec3d point;
    Vec3d normal;
  };
  std::array<std::vector<Touch>, kNumJoints> touching;
  const auto search = static_cast<float>(std::max(0.03, 2.0 * options.contact_distance_m));
  for (int v = 0; v < model.num_vertices(); ++v) {
    const Vec3f p = vertices.row(v).transpose();
    const auto closest = object.Closest(p, search);
    if (!closest) continue;
    const bool inside = object.Contains(p);
    if (inside) q.hand_in_object_m = std::max(q.hand_in_object_m, double{closest->distance});
    const double sd = inside ? -closest->distance : closest->distance;
    if (sd > options.contact_distance_m) continue;
    const int part = anatomy.PartOf(v);
    ++q.num_contact_vertices;
    if (anatomy.IsDorsal(v)) ++q.num_dorsal_contact_vertices;
    touching[static_cast<std::size_t>(part)].push_back(
        {v, closest->point.cast<double>(), FaceNormal(object_mesh, closest->face)});
  }
  for (int v : anatomy.palm_surface()) {
    const Vec3f p = vertices.row(v).transpose();
    if (SignedDistance(object, p, search) <= options.contact_distance_m) {
      q.palm_contact = true;
      break;
    }
  }

  // Contacts: up to `max_contacts_per_part` touching vertices per part, farthest-point spread.
  std::vector<std::pair<int, GraspContact>> tagged;
  for (int part = 0; part < kNumJoints; ++part) {
    const auto& t = touching[static_cast<std::size_t>(part)];
    if (t.empty()) continue;
    q.touches[static_cast<std::size_t>(part)] = part != kPalmPart || q.palm_contact;
    if (part != kPalmPart) ++q.num_touching_segments;
    std::vector<std::size_t> chosen = {0};
    std::vector<double> distance(t.size(), std::numeric_limits<double>::infinity());
    while (static_cast<int>(chosen.size()) < options.max_contacts_per_part) {
      std::size_t best = 0;
      double best_distance = 0.0;
      for (std::size_t i = 0; i < t.size(); ++i) {
        distance[i] = std::min(distance[i], (t[i].point - t[chosen.back()].point).norm());
        if (distance[i] > best_distance) {
          best_distance = distance[i];
          best = i;
        }
      }
      if (best_distance < 1e-4) break;
      chosen.push_back(best);
    }
    for (std::size_t i : chosen) tagged.push_back({part, {t[i].point, t[i].normal}});
  }
  for (const auto& [part_a, a] : tagged) {
    if (part_a < JointOf(kThumb, 0)) continue;
    for (const auto& [part_b, b] : tagged) {
      if (part_b == kPalmPart || part_b >= JointOf(kThumb, 0)) continue;
      if (a.normal.dot(b.normal) < kOppositionCosine) q.thumb_opposition = true;
    }
  }
  for (const auto& [part, contact] : tagged) q.contacts.push_back(contact);

  const Vec3d lo = object_mesh.vertices.colwise().minCoeff().cast<double>().transpose();
  const Vec3d hi = object_mesh.vertices.colwise().maxCoeff().cast<double>().transpose();
  q.force_closure = IsForceClosure(q.contacts, 0.5 * (lo + hi), 0.5 * (hi - lo).norm(),
                                   options.force_closure);

  // Object vertices inside the hand: only those within the hand's bounding box can be.
  const Vec3f hand_lo = vertices.colwise().minCoeff().transpose().array() - 0.002f;
  const Vec3f hand_hi = vertices.colwise().maxCoeff().transpose().array() + 0.002f;
  std::vector<int> near;
  for (Eigen::Index v = 0; v < object_mesh.vertices.rows(); ++v) {
    const Vec3f p = object_mesh.vertices.row(v).transpose();
    if ((p.array() >= hand_lo.array()).all() && (p.array() <= hand_hi.array()).all()) {
      near.push_back(static_cast<int>(v));
    }
  }
  if (!near.empty()) {
    Points3f points(static_cast<Eigen::Index>(near.size()), 3);
    for (std::size_t i = 0; i < near.size(); ++i) {
      points.row(static_cast<Eigen::Index>(i)) = object_mesh.vertices.row(near[i]);
    }
    const RayScene hand_scene(device, hand_mesh);
    q.object_in_hand_m = ComputePenetrationDepth(points, hand_scene).max_mm / 1000.0;
  }
  q.self_penetration_m = anatomy.Measure(vertices).max_depth_m;
  q.required_contacts = RequiredContacts(q, type);
  return q;
}

bool Accepted(const GraspQuality& q, GraspType type, const GraspQualityOptions& options) {
  return q.hand_in_object_m <= options.max_penetration_m &&
         q.object_in_hand_m <= options.max_penetration_m &&
         q.self_penetration_m <= options.max_self_penetration_m &&
         q.num_dorsal_contact_vertices == 0 && q.required_contacts &&
         (!RequiresForceClosure(type) || q.force_closure);
}

}  // namespace toch::replay
