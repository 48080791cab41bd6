#pragma once

/// Geometry value types shared by every module.
///
/// Units are metres. Point sets are row-major `N x 3` matrices of `float`, the layout Embree reads
/// without a copy. Frames are in the names (`p_obj`, `hand_in_obj`, `T_world_object`).

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace toch {

/// `N x 3` points or vectors, one per row, in metres.
using Points3f = Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>;
/// `F x 3` vertex indices of triangles, one triangle per row, counter-clockwise seen from outside.
using Faces = Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor>;

using Vec3f = Eigen::Vector3f;
using Vec3d = Eigen::Vector3d;

}  // namespace toch
