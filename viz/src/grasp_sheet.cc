#include "toch/viz/grasp_sheet.h"

#include <algorithm>
#include <stdexcept>

#include "toch/viz/chart.h"
#include "toch/viz/grasp_view.h"

namespace toch::viz {

cv::Mat RenderGraspPanel(const Mesh& object, const Mesh& hand, const Points3f& contacts,
                         const Vec3d& up, const std::string& caption, int view_px,
                         int num_views) {
  if (view_px < 64) {
    throw std::invalid_argument("RenderGraspPanel: view_px = " + std::to_string(view_px) +
                                " is below 64");
  }
  const std::vector<LookAtCamera> cameras = GraspCameras(object, hand, up, 1.0, num_views);
  std::vector<cv::Mat> views;
  for (const LookAtCamera& camera : cameras) {
    views.push_back(RenderGrasp(object, hand, {}, contacts, camera, view_px, view_px));
  }
  cv::Mat panel;
  cv::hconcat(views, panel);
  PutLabel(panel, caption, cv::Point(6, 16));
  return panel;
}

cv::Mat TileRows(const std::vector<std::vector<cv::Mat>>& rows, int gap_px) {
  int width = 0, height = 0;
  for (const auto& row : rows) {
    int row_width = 0, row_height = 0;
    for (const cv::Mat& image : row) {
      if (image.type() != CV_8UC3) {
        throw std::invalid_argument("TileRows: an image is not 8-bit BGR");
      }
      row_width += image.cols + gap_px;
      row_height = std::max(row_height, image.rows);
    }
    width = std::max(width, row_width);
    if (row_height > 0) height += row_height + gap_px;
  }
  if (width == 0 || height == 0) throw std::invalid_argument("TileRows: no image");
  cv::Mat sheet(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  int y = 0;
  for (const auto& row : rows) {
    int x = 0, row_height = 0;
    for (const cv::Mat& image : row) {
      image.copyTo(sheet(cv::Rect(x, y, image.cols, image.rows)));
      x += image.cols + gap_px;
      row_height = std::max(row_height, image.rows);
    }
    if (row_height > 0) y += row_height + gap_px;
  }
  return sheet;
}

}  // namespace toch::viz
