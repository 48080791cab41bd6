#include "toch/viz/render.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <string>

namespace toch::viz {
namespace {

using Points3d = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

/// Twice the signed area of the screen triangle `(a, b, p)`.
double Edge(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& p) {
  return (b.x() - a.x()) * (p.y() - a.y()) - (b.y() - a.y()) * (p.x() - a.x());
}

Eigen::Vector3d ToVector(const Bgr& c) { return {double(c[0]), double(c[1]), double(c[2])}; }

void CheckColours(const MeshColours& colours, Eigen::Index num_vertices, Eigen::Index num_faces) {
  const auto n = static_cast<Eigen::Index>(colours.colours().size());
  switch (colours.kind()) {
    case MeshColours::Kind::kUniform:
      if (n != 1) throw std::invalid_argument("DrawMesh: a uniform colour needs exactly one");
      return;
    case MeshColours::Kind::kPerVertex:
      if (n != num_vertices) {
        throw std::invalid_argument("DrawMesh: " + std::to_string(n) + " vertex colours for " +
                                    std::to_string(num_vertices) + " vertices");
      }
      return;
    case MeshColours::Kind::kPerFace:
      if (n != num_faces) {
        throw std::invalid_argument("DrawMesh: " + std::to_string(n) + " face colours for " +
                                    std::to_string(num_faces) + " faces");
      }
      return;
  }
}

/// The palette entry of corner `k` of face `f`.
std::size_t ColourIndex(MeshColours::Kind kind, const Faces& faces, Eigen::Index f, int k) {
  if (kind == MeshColours::Kind::kPerVertex) return static_cast<std::size_t>(faces(f, k));
  if (kind == MeshColours::Kind::kPerFace) return static_cast<std::size_t>(f);
  return 0;
}

}  // namespace

Canvas::Canvas(int width, int height, const LookAtCamera& camera, Bgr background, int supersampling,
               const Light& light)
    : width_(width),
      height_(height),
      supersampling_(supersampling),
      T_camera_world_(camera.T_camera_world()),
      light_(light) {
  if (width < 1 || height < 1) {
    throw std::invalid_argument("Canvas: the image size " + std::to_string(width) + " x " +
                                std::to_string(height) + " must be at least 1 x 1");
  }
  if (supersampling < 1 || supersampling > 8) {
    throw std::invalid_argument("Canvas: supersampling = " + std::to_string(supersampling) +
                                " must be in [1, 8]");
  }
  if (!light.direction_camera.allFinite() || light.direction_camera.norm() == 0.0) {
    throw std::invalid_argument("Canvas: the light direction is zero or not finite");
  }
  const int w = width * supersampling, h = height * supersampling;
  focal_px_ = 0.5 * h / std::tan(0.5 * camera.vertical_fov_rad);
  cx_px_ = 0.5 * w;
  cy_px_ = 0.5 * h;
  colour_ = cv::Mat(h, w, CV_8UC3, cv::Scalar(background[0], background[1], background[2]));
  depth_ = cv::Mat(h, w, CV_32F, cv::Scalar(std::numeric_limits<float>::infinity()));
}

std::optional<Vec3d> Canvas::Project(const Vec3d& p_world) const {
  const Vec3d p = T_camera_world_ * p_world;
  if (!(p.z() >= kNearPlaneM)) return std::nullopt;
  const double s = 1.0 / supersampling_;
  return Vec3d(s * (focal_px_ * p.x() / p.z() + cx_px_), s * (focal_px_ * p.y() / p.z() + cy_px_),
               p.z());
}

void Canvas::DrawMesh(const Points3f& vertices_world, const Faces& faces,
                      const MeshColours& colours, const MeshStyle& style) {
  if (!(style.opacity > 0.0 && style.opacity <= 1.0)) {
    throw std::invalid_argument("DrawMesh: opacity = " + std::to_string(style.opacity) +
                                " must be in (0, 1]");
  }
  if (style.opacity == 1.0) {
    Rasterise(vertices_world, faces, colours, colour_, depth_);
    return;
  }
  cv::Mat colour(colour_.size(), CV_8UC3, cv::Scalar::all(0));
  cv::Mat depth(depth_.size(), CV_32F, cv::Scalar(std::numeric_limits<float>::infinity()));
  Rasterise(vertices_world, faces, colours, colour, depth);
  const double a = style.opacity;
  for (int j = 0; j < colour_.rows; ++j) {
    for (int i = 0; i < colour_.cols; ++i) {
      const float z = depth.at<float>(j, i);
      if (!(z < depth_.at<float>(j, i))) continue;
      Bgr& out = colour_.at<Bgr>(j, i);
      const Bgr& in = colour.at<Bgr>(j, i);
      for (int k = 0; k < 3; ++k) {
        out[k] = cv::saturate_cast<uchar>(a * in[k] + (1.0 - a) * out[k]);
      }
      depth_.at<float>(j, i) = z;
    }
  }
}

void Canvas::Rasterise(const Points3f& vertices_world, const Faces& faces,
                       const MeshColours& colours, cv::Mat& colour, cv::Mat& depth) const {
  const Eigen::Index num_vertices = vertices_world.rows();
  if (!vertices_world.allFinite()) throw std::invalid_argument("DrawMesh: a vertex is not finite");
  if (faces.size() > 0 && (faces.minCoeff() < 0 || faces.maxCoeff() >= num_vertices)) {
    throw std::invalid_argument("DrawMesh: a face index is outside [0, " +
                                std::to_string(num_vertices) + ")");
  }
  CheckColours(colours, num_vertices, faces.rows());

  // Vertices and area-weighted vertex normals in the camera frame.
  const Eigen::Matrix3d R = T_camera_world_.linear();
  const Points3d p = (vertices_world.cast<double>() * R.transpose()).rowwise() +
                     T_camera_world_.translation().transpose();
  Points3d normals = Points3d::Zero(num_vertices, 3);
  for (Eigen::Index f = 0; f < faces.rows(); ++f) {
    const Eigen::RowVector3d n =
        (p.row(faces(f, 1)) - p.row(faces(f, 0))).cross(p.row(faces(f, 2)) - p.row(faces(f, 0)));
    for (int k = 0; k < 3; ++k) normals.row(faces(f, k)) += n;
  }
  const Vec3d light = light_.direction_camera.normalized();
  std::vector<Eigen::Vector3d> palette(colours.colours().size());
  std::transform(colours.colours().begin(), colours.colours().end(), palette.begin(), ToVector);

  for (Eigen::Index f = 0; f < faces.rows(); ++f) {
    const int idx[3] = {faces(f, 0), faces(f, 1), faces(f, 2)};
    Eigen::Vector2d s[3];
    double inv_z[3];
    bool visible = true;
    for (int k = 0; k < 3; ++k) {
      const double z = p(idx[k], 2);
      if (!(z >= kNearPlaneM)) visible = false;
      inv_z[k] = 1.0 / z;
      s[k] = {focal_px_ * p(idx[k], 0) * inv_z[k] + cx_px_,
              focal_px_ * p(idx[k], 1) * inv_z[k] + cy_px_};
    }
    if (!visible) continue;
    const double area = Edge(s[0], s[1], s[2]);
    if (std::abs(area) < 1e-12) continue;
    const Eigen::RowVector3d face_normal =
        (p.row(idx[1]) - p.row(idx[0])).cross(p.row(idx[2]) - p.row(idx[0]));
    Eigen::Vector3d n[3], c[3];
    for (int k = 0; k < 3; ++k) {
      const Eigen::RowVector3d v = normals.row(idx[k]);
      n[k] = (v.squaredNorm() > 0.0 ? v : face_normal).transpose();
      c[k] = palette[ColourIndex(colours.kind(), faces, f, k)];
    }
    const double lo_u = std::min({s[0].x(), s[1].x(), s[2].x()});
    const double hi_u = std::max({s[0].x(), s[1].x(), s[2].x()});
    const double lo_v = std::min({s[0].y(), s[1].y(), s[2].y()});
    const double hi_v = std::max({s[0].y(), s[1].y(), s[2].y()});
    const int i0 = std::max(0, static_cast<int>(std::ceil(lo_u - 0.5)));
    const int i1 = std::min(colour.cols - 1, static_cast<int>(std::floor(hi_u - 0.5)));
    const int j0 = std::max(0, static_cast<int>(std::ceil(lo_v - 0.5)));
    const int j1 = std::min(colour.rows - 1, static_cast<int>(std::floor(hi_v - 0.5)));
    for (int j = j0; j <= j1; ++j) {
      for (int i = i0; i <= i1; ++i) {
        const Eigen::Vector2d q(i + 0.5, j + 0.5);
        double w[3] = {Edge(s[1], s[2], q) / area, Edge(s[2], s[0], q) / area, 0.0};
        w[2] = 1.0 - w[0] - w[1];
        if (w[0] < 0.0 || w[1] < 0.0 || w[2] < 0.0) continue;
        // Perspective-correct weights: screen weights over depth, renormalised.
        double b[3] = {w[0] * inv_z[0], w[1] * inv_z[1], w[2] * inv_z[2]};
        const double z = 1.0 / (b[0] + b[1] + b[2]);
        float& stored = depth.at<float>(j, i);
        if (!(z < stored)) continue;
        for (double& bk : b) bk *= z;
        Eigen::Vector3d normal = b[0] * n[0] + b[1] * n[1] + b[2] * n[2];
        const Eigen::Vector3d point = b[0] * p.row(idx[0]).transpose() +
                                      b[1] * p.row(idx[1]).transpose() +
                                      b[2] * p.row(idx[2]).transpose();
        if (normal.dot(point) > 0.0) normal = -normal;  // face the camera at the origin
        const double norm = normal.norm();
        const double lambert = norm > 0.0 ? std::max(0.0, normal.dot(light) / norm) : 0.0;
        const double shade = light_.ambient + light_.diffuse * lambert;
        const Eigen::Vector3d rgb = shade * (b[0] * c[0] + b[1] * c[1] + b[2] * c[2]);
        stored = static_cast<float>(z);
        colour.at<Bgr>(j, i) =
            Bgr(cv::saturate_cast<uchar>(rgb[0]), cv::saturate_cast<uchar>(rgb[1]),
                cv::saturate_cast<uchar>(rgb[2]));
      }
    }
  }
}

void Canvas::DrawMarkers(const Points3f& points_world, const MarkerStyle& style) {
  if (!points_world.allFinite()) throw std::invalid_argument("DrawMarkers: a point is not finite");
  if (!(style.radius_px > 0.0) || !(style.outline_px >= 0.0)) {
    throw std::invalid_argument("DrawMarkers: the radius must be positive, the outline >= 0");
  }
  struct Marker {
    double u, v, z;
  };
  std::vector<Marker> markers;
  const double ss = supersampling_;
  for (Eigen::Index k = 0; k < points_world.rows(); ++k) {
    const auto q = Project(points_world.row(k).transpose().cast<double>());
    if (!q) continue;
    const double u = ss * q->x(), v = ss * q->y();
    const int i = static_cast<int>(std::floor(u)), j = static_cast<int>(std::floor(v));
    if (i < 0 || j < 0 || i >= colour_.cols || j >= colour_.rows) continue;
    if (q->z() > depth_.at<float>(j, i) + style.depth_tolerance_m) continue;
    markers.push_back({u, v, q->z()});
  }
  std::sort(markers.begin(), markers.end(),
            [](const Marker& a, const Marker& b) { return a.z > b.z; });
  constexpr int kShift = 4;  // sub-pixel bits of cv::circle
  constexpr double kScale = 1 << kShift;
  for (const Marker& m : markers) {
    const cv::Point centre(static_cast<int>(std::lround(kScale * (m.u - 0.5))),
                           static_cast<int>(std::lround(kScale * (m.v - 0.5))));
    if (style.outline && style.outline_px > 0.0) {
      const auto& o = *style.outline;
      cv::circle(colour_, centre,
                 static_cast<int>(std::lround(kScale * ss * (style.radius_px + style.outline_px))),
                 cv::Scalar(o[0], o[1], o[2]), cv::FILLED, cv::LINE_AA, kShift);
    }
    cv::circle(colour_, centre, static_cast<int>(std::lround(kScale * ss * style.radius_px)),
               cv::Scalar(style.fill[0], style.fill[1], style.fill[2]), cv::FILLED, cv::LINE_AA,
               kShift);
  }
}

cv::Mat Canvas::Image() const {
  if (supersampling_ == 1) return colour_.clone();
  cv::Mat out;
  cv::resize(colour_, out, cv::Size(width_, height_), 0.0, 0.0, cv::INTER_AREA);
  return out;
}

}  // namespace toch::viz
