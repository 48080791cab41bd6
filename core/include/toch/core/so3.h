#pragma once

/// Rotations as axis-angle vectors: the exponential and logarithm maps of SO(3).
///
///   Exp(w) = the rotation by |w| radians about w / |w| (the identity for w = 0),
///   Log(R) = the axis-angle vector of R, with |Log(R)| in [0, π].
///
/// `Log(Exp(w)) = w` for |w| < π. MANO's joint rotations (`HandParams::pose`) are such vectors.

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace toch::so3 {

inline Eigen::Matrix3d Exp(const Eigen::Vector3d& w) {
  const double angle = w.norm();
  if (angle < 1e-12) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
}

inline Eigen::Vector3d Log(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

}  // namespace toch::so3
