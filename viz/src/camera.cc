#include "toch/viz/camera.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace toch::viz {
namespace {

constexpr double kPi = 3.14159265358979323846;

void CheckFov(double vertical_fov_rad) {
  if (!(vertical_fov_rad > 0.0 && vertical_fov_rad < kPi)) {
    throw std::invalid_argument("LookAtCamera: vertical_fov_rad = " +
                                std::to_string(vertical_fov_rad) + " must be in (0, pi)");
  }
}

/// Rows: the camera's x (right), y (down) and z (forward) axes in the world frame.
Eigen::Matrix3d CameraAxes(const Vec3d& forward, const Vec3d& up) {
  if (!forward.allFinite() || forward.norm() == 0.0) {
    throw std::invalid_argument("LookAtCamera: the view direction is zero or not finite");
  }
  const Vec3d z = forward.normalized();
  const Vec3d side = z.cross(up);
  if (!side.allFinite() || side.norm() < 1e-9 * std::max(1.0, up.norm())) {
    throw std::invalid_argument(
        "LookAtCamera: `up` is zero or parallel to the view direction; pass another up vector");
  }
  const Vec3d x = side.normalized();
  Eigen::Matrix3d R;
  R.row(0) = x.transpose();
  R.row(1) = z.cross(x).transpose();
  R.row(2) = z.transpose();
  return R;
}

}  // namespace

Eigen::Isometry3d LookAtCamera::T_camera_world() const {
  CheckFov(vertical_fov_rad);
  const Eigen::Matrix3d R = CameraAxes(target - eye, up);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R;
  T.translation() = -R * eye;
  return T;
}

LookAtCamera FrameLookAt(const Points3f& points_world, const Vec3d& view_direction, const Vec3d& up,
                         double aspect, double fill, double vertical_fov_rad) {
  CheckFov(vertical_fov_rad);
  if (points_world.rows() == 0) throw std::invalid_argument("FrameLookAt: no points to frame");
  if (!points_world.allFinite()) throw std::invalid_argument("FrameLookAt: a point is not finite");
  if (!(fill > 0.0 && fill <= 1.0)) {
    throw std::invalid_argument("FrameLookAt: fill = " + std::to_string(fill) +
                                " must be in (0, 1]");
  }
  if (!(aspect > 0.0 && std::isfinite(aspect))) {
    throw std::invalid_argument("FrameLookAt: aspect = " + std::to_string(aspect) +
                                " must be positive and finite");
  }
  const Eigen::Matrix3d R = CameraAxes(view_direction, up);
  const Eigen::Matrix<double, Eigen::Dynamic, 3> q =
      points_world.cast<double>() * R.transpose();  // rows: the points in camera axes
  const Vec3d lo = q.colwise().minCoeff().transpose(), hi = q.colwise().maxCoeff().transpose();
  // Centre the box laterally; the depth of the centre is the box's middle.
  const Vec3d centre = 0.5 * (lo + hi);
  const double tan_v = fill * std::tan(0.5 * vertical_fov_rad), tan_h = aspect * tan_v;
  double distance = 0.0;
  for (Eigen::Index i = 0; i < q.rows(); ++i) {
    const Vec3d p = q.row(i).transpose() - centre;
    // The point is at depth `distance + p.z()`; it must fit in both half-angles and lie ahead.
    distance = std::max(
        {distance, std::abs(p.x()) / tan_h - p.z(), std::abs(p.y()) / tan_v - p.z(), 1e-3 - p.z()});
  }
  LookAtCamera camera;
  camera.target = R.transpose() * centre;
  camera.eye = camera.target - distance * R.row(2).transpose();
  camera.up = up;
  camera.vertical_fov_rad = vertical_fov_rad;
  return camera;
}

}  // namespace toch::viz
