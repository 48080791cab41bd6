#pragma once

/// The mirror `x → −x` that turns a left hand's world into a right hand's (hand_params.h has the
/// parameters' side of it). A mirrored mesh has its winding reversed, so it still faces outwards.

#include "toch/core/mesh.h"

namespace toch {

/// `M·p` for each row, `M = diag(−1, 1, 1)`.
inline Points3f MirroredPoints(Points3f points) {
  points.col(0) = -points.col(0);
  return points;
}

/// The vertices mirrored and the winding reversed.
inline Mesh MirroredMesh(Mesh mesh) {
  mesh.vertices = MirroredPoints(std::move(mesh.vertices));
  mesh.faces.col(1).swap(mesh.faces.col(2));
  return mesh;
}

/// `M·T·M`: the pose that maps mirrored points as `T` maps the originals.
inline Eigen::Isometry3d MirroredPose(const Eigen::Isometry3d& T) {
  const Eigen::Matrix3d M = Eigen::Vector3d(-1.0, 1.0, 1.0).asDiagonal();
  Eigen::Isometry3d m = Eigen::Isometry3d::Identity();
  m.linear() = M * T.linear() * M;
  m.translation() = M * T.translation();
  return m;
}

}  // namespace toch
