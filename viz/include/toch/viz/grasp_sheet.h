#pragma once

/// A contact sheet of grasps: each grasp a panel of views side by side with a caption, panels
/// tiled in rows.
///
/// A panel shows the hand and the object (grasp_view.h: the hand opaque, the object translucent,
/// the contacts as markers) from `num_views` `GraspCameras` views, each `view_px` pixels square,
/// with `up` up, and the caption written across the top of the first view. Pixels and colours are
/// OpenCV's (BGR, 8-bit, 3 channels).

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "toch/core/mesh.h"

namespace toch::viz {

/// One grasp from `num_views` views. Throws `std::invalid_argument` as `GraspCameras` and
/// `RenderGrasp` do, and for `view_px` below 64.
cv::Mat RenderGraspPanel(const Mesh& object, const Mesh& hand, const Points3f& contacts,
                         const Vec3d& up, const std::string& caption, int view_px = 240,
                         int num_views = 2);

/// `rows` of images tiled left to right, top to bottom, `gap_px` of white between them; a short
/// row is padded with white. Throws `std::invalid_argument` when there is no image or an image
/// is not 8-bit BGR.
cv::Mat TileRows(const std::vector<std::vector<cv::Mat>>& rows, int gap_px = 4);

}  // namespace toch::viz
