#pragma once

/// The TOCH field (Zhou et al., ECCV 2022, Section 3.1 and Algorithm 1): for each sampled object
/// point `o` with normal `n`, a correspondence flag `c`, a signed distance `d` along the normal,
/// and the corresponding point `y` of the canonical hand.
///
/// For each point, with the authors' details:
///  1. The point is inside the hand when the first hand surface met along `+n` is a back face:
///     from inside a closed, outward-oriented surface every ray first meets a back face. Then
///     `s = −1`, else `s = +1`.
///  2. A ray from `o` along `s·n` finds the first hand hit `p1` at distance `t1`. No hit: `c = 0`.
///  3. Concavity check: a ray from `o + ε·s·n` along `s·n` against the object. If the object is
///     met before the hand (a concave part of the object is in the way), `c = 0`.
///  4. `d = s·t1` (negative inside the hand). Correspondences with `d > max_distance` are dropped.
///  5. `y` applies the hit's barycentric coordinates to the same triangle of the canonical (rest,
///     zero-shape) template.
/// Where `c = 0`, `d` and `y` are zero.
///
/// Everything is in one frame, the object's by convention (`hand_in_obj`). The field depends only
/// on the relative pose of hand and object, so any common frame gives the same field.

#include <memory>
#include <vector>

#include "toch/core/raycast.h"
#include "toch/core/status.h"

namespace toch {

struct FieldOptions {
  /// Correspondences with a distance `d` above this are dropped (`c = 0`), metres.
  double max_distance = 0.10;
  /// Offset `ε` of the concavity ray's origin along the ray, metres.
  double concavity_offset = 1e-4;

  /// Each field must be positive and finite.
  Status Validate() const;
};

/// One frame's field over `N` object points.
struct TochField {
  /// `N` flags: 1 where the point has a correspondence on the hand.
  std::vector<uint8_t> c;
  /// `N` signed distances along the normal to the corresponding hand point, metres, negative
  /// when the object point is inside the hand; 0 where `c = 0`.
  Eigen::VectorXf d;
  /// `N x 3` corresponding points on the canonical template, metres; 0 where `c = 0`.
  Points3f y;

  int size() const { return static_cast<int>(c.size()); }
  int num_correspondences() const;
};

/// Computes fields of one object against a hand that deforms from frame to frame. The object's
/// BVH is built once (or shared, prepared elsewhere); the hand's is refitted on each call.
class FieldComputer {
 public:
  /// `hand_faces` is the topology of every hand passed to `Compute`, `canonical_vertices` the
  /// template in which `y` is expressed (same vertex count). Throws `std::invalid_argument` for
  /// invalid options or mismatched sizes.
  FieldComputer(const RayDevice& device, const Mesh& object, const Faces& hand_faces,
                const Points3f& canonical_vertices, const FieldOptions& options = {});
  /// The same on an object scene built once and shared, read-only, by many computers (a
  /// static scene's queries are thread-safe). Precondition: `object` is not null.
  FieldComputer(const RayDevice& device, std::shared_ptr<const RayScene> object,
                const Faces& hand_faces, const Points3f& canonical_vertices,
                const FieldOptions& options = {});

  /// The field at `points` with unit `normals` (the object's samples) for a hand with vertices
  /// `hand_vertices`, all in the same frame. Precondition: `hand_vertices` has the canonical
  /// vertex count; `points` and `normals` have the same number of rows.
  TochField Compute(const Points3f& points, const Points3f& normals, const Points3f& hand_vertices);

  const RayScene& object_scene() const { return *object_; }
  const RayScene& hand_scene() const { return hand_; }

 private:
  FieldOptions options_;
  std::shared_ptr<const RayScene> object_;
  RayScene hand_;
  Points3f canonical_;
};

}  // namespace toch
