#pragma once

/// Ray casting against triangle meshes, through Embree 3.
///
/// `RayDevice` owns one Embree device and routes its errors to the log and to an exception.
/// `RayScene` owns one scene of one triangle mesh and follows Embree's commit lifecycle: the
/// geometry's buffers are set, the geometry is committed and attached, then the scene is committed
/// and is ready for queries. A *deformable* scene keeps its topology and takes new vertex positions
/// with `UpdateVertices`, which refits the BVH instead of rebuilding it (the hand, every frame).
///
/// Queries are const and thread-safe once the scene is committed.

#include <Eigen/Geometry>
#include <limits>
#include <memory>
#include <optional>

#include "toch/core/mesh.h"

namespace toch {

/// One Embree device. Create one per process (or per thread pool) and share it between scenes.
class RayDevice {
 public:
  /// Throws `std::runtime_error` when Embree cannot create a device.
  RayDevice();
  ~RayDevice();
  RayDevice(const RayDevice&) = delete;
  RayDevice& operator=(const RayDevice&) = delete;

  /// The underlying `RTCDevice`, as an opaque pointer for `RayScene`.
  void* handle() const { return device_; }

 private:
  void* device_ = nullptr;
};

/// The first intersection of a ray with a scene's mesh.
struct RayHit {
  /// Distance along the (unit) ray direction, metres.
  float t;
  /// The triangle hit.
  int face;
  /// Barycentric coordinates of the hit on that triangle: `p = (1-u-v)·a + u·b + v·c` for the
  /// triangle's vertices `(a, b, c)` in the face's order.
  float u;
  float v;
  /// Unnormalised geometric normal of the triangle, pointing out of a counter-clockwise face.
  Vec3f normal;
};

/// The closest point of a scene's mesh to a query point.
struct ClosestPoint {
  Vec3f point;
  float distance;
  int face;
  /// Barycentric coordinates on `face`, as in `RayHit`.
  float u;
  float v;
};

/// The farthest from the origin, metres, that a query point or ray origin may lie along any axis.
/// Embree's kernels require every ray and query to stay within about ±1.8e18 and abort the
/// process otherwise, so `RayScene` answers a query beyond this (or not finite) itself: no hit,
/// not inside, no closest point. Nothing of a hand-object scene lies a billion kilometres away.
inline constexpr float kMaxQueryCoordinateM = 1e12f;

class RayScene {
 public:
  enum class Motion {
    /// Built once with the highest-quality BVH: objects.
    kStatic,
    /// Vertices move every frame and the BVH is refitted: hands.
    kDeformable,
  };

  /// Builds and commits a scene of `mesh`. Throws `std::runtime_error` on an Embree error.
  RayScene(const RayDevice& device, const Mesh& mesh, Motion motion = Motion::kStatic);
  ~RayScene();
  RayScene(RayScene&&) noexcept;
  RayScene& operator=(RayScene&&) noexcept;
  RayScene(const RayScene&) = delete;
  RayScene& operator=(const RayScene&) = delete;

  /// Replaces the vertex positions and recommits. Precondition: the scene is `kDeformable` and
  /// `vertices` has the scene's vertex count.
  void UpdateVertices(const Points3f& vertices);

  /// The first hit along `origin + t·direction` for `t` in `[t_near, t_far]`; none when `origin`
  /// lies beyond `kMaxQueryCoordinateM` or `origin` or `direction` is not finite. Precondition:
  /// `direction` has unit length.
  std::optional<RayHit> FirstHit(const Vec3f& origin, const Vec3f& direction, float t_near = 0.0f,
                                 float t_far = std::numeric_limits<float>::infinity()) const;

  /// Whether `point` lies inside the closed mesh. From inside a closed, outward-oriented surface
  /// the first hit along any ray is a back face. Three fixed, mutually skew directions vote, so
  /// that a ray grazing an edge cannot flip the answer. Precondition: the mesh is closed.
  bool Contains(const Vec3f& point) const;

  /// The closest point of the mesh within `max_distance` of `point`, if any; none when `point`
  /// lies beyond `kMaxQueryCoordinateM` or is not finite.
  std::optional<ClosestPoint> Closest(
      const Vec3f& point, float max_distance = std::numeric_limits<float>::infinity()) const;

  const Mesh& mesh() const { return mesh_; }
  /// The axis-aligned bounding box of the mesh's vertices, metres (empty for a mesh without
  /// vertices); kept current by `UpdateVertices`.
  const Eigen::AlignedBox3f& bounds() const { return bounds_; }

 private:
  struct Impl;
  void UpdateBounds();

  Mesh mesh_;
  Eigen::AlignedBox3f bounds_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace toch
