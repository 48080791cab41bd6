#pragma once

/// A pinhole camera placed by look-at, and the framing of a set of points.
///
/// Units are metres and radians. The camera frame is OpenCV's: `x` to the right of the image,
/// `y` down, `z` forward along the optical axis, so a point in front of the camera has `z > 0`.
/// `T_camera_world` maps world points into it, `p_camera = T_camera_world · p_world`.
///
/// The camera has no resolution: the image it is rendered into (render.h) sets it. With an image
/// of `W x H` pixels the focal length is `f = (H / 2) / tan(vertical_fov_rad / 2)` pixels and the
/// principal point the image centre, so the horizontal field of view follows from the aspect.

#include <Eigen/Geometry>

#include "toch/core/types.h"

namespace toch::viz {

struct LookAtCamera {
  /// The camera's centre, world frame.
  Vec3d eye = Vec3d(0.0, 0.0, 1.0);
  /// The point at the image centre, world frame.
  Vec3d target = Vec3d::Zero();
  /// The world direction that points up in the image (it need not be orthogonal to the view).
  Vec3d up = Vec3d::UnitY();
  /// Vertical field of view, radians, in (0, pi).
  double vertical_fov_rad = 0.6;

  /// World to camera. Throws `std::invalid_argument` when `eye` equals `target`, when `up` is
  /// zero or parallel to the view direction, or when the field of view is outside (0, pi).
  Eigen::Isometry3d T_camera_world() const;
};

/// The camera that looks along `view_direction` (world frame, from the camera into the scene;
/// any length but zero) with `up` up, and sees every one of `points_world` with a margin: the
/// points' extent fills at most `fill` (in (0, 1]) of the image's width and height, and their
/// bounding box is centred in the image. `aspect` is the image's width over its height.
/// Throws `std::invalid_argument` for no points, a non-finite point, a zero or non-finite
/// direction, `up` parallel to it, or `fill`, `aspect` or `vertical_fov_rad` out of range.
LookAtCamera FrameLookAt(const Points3f& points_world, const Vec3d& view_direction, const Vec3d& up,
                         double aspect, double fill = 0.85, double vertical_fov_rad = 0.6);

}  // namespace toch::viz
