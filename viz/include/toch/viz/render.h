#pragma once

/// A z-buffered rasteriser of triangle meshes and point markers into an OpenCV image.
///
/// A `Canvas` is one picture of a scene seen by one `LookAtCamera` (camera.h): a colour image and
/// a depth buffer of the same size. Meshes are drawn with a z-buffer, so the nearer surface wins
/// whatever the drawing order; markers are drawn over the meshes.
///
/// Units and frames: positions are metres in the world frame of the camera; depth is the camera's
/// `z` (metres along the optical axis, not the distance to the eye). Pixels are OpenCV's: `u` to
/// the right, `v` down, the image's top-left corner at `(0, 0)` and the centre of pixel `(i, j)`
/// at `(i + 0.5, j + 0.5)`. Colours are `cv::Vec3b` in OpenCV's BGR order.
///
/// Shading is Lambert's: a surface of colour `c` with unit normal `n` is drawn as
/// `c · (ambient + diffuse · max(0, n · l))` for the light direction `l` (towards the light, in
/// the camera frame). Normals are per vertex (area-weighted over the adjacent faces) and
/// interpolated, and face the camera (two-sided lighting), so open meshes shade as well as closed
/// ones. Depths and colours are interpolated with perspective correction.
///
/// Anti-aliasing: the canvas draws at `supersampling` times the output size and `Image()` averages
/// each block (`cv::INTER_AREA`). Marker radii and outline widths are output pixels.
///
/// Triangles with a vertex closer than `kNearPlaneM` to the camera's plane (or behind it) are not
/// drawn. Everything is deterministic and single-threaded.

#include <limits>
#include <opencv2/core.hpp>
#include <optional>
#include <vector>

#include "toch/core/types.h"
#include "toch/viz/camera.h"

namespace toch::viz {

/// BGR, as OpenCV stores colour images.
using Bgr = cv::Vec3b;

/// The light of a canvas.
struct Light {
  /// Towards the light, camera frame (x right, y down, z forward); any nonzero length. The
  /// default lights from above left of the camera.
  Vec3d direction_camera = Vec3d(-0.4, -0.6, -1.0);
  /// Ambient and diffuse weights; with the defaults a surface facing the light has its colour.
  double ambient = 0.35;
  double diffuse = 0.65;
};

/// The colours of a mesh: one for all, one per vertex (interpolated over each face) or one per
/// face.
class MeshColours {
 public:
  static MeshColours Uniform(Bgr colour) { return MeshColours(Kind::kUniform, {colour}); }
  static MeshColours PerVertex(std::vector<Bgr> colours) {
    return MeshColours(Kind::kPerVertex, std::move(colours));
  }
  static MeshColours PerFace(std::vector<Bgr> colours) {
    return MeshColours(Kind::kPerFace, std::move(colours));
  }

  enum class Kind { kUniform, kPerVertex, kPerFace };
  Kind kind() const { return kind_; }
  const std::vector<Bgr>& colours() const { return colours_; }

 private:
  MeshColours(Kind kind, std::vector<Bgr> colours) : kind_(kind), colours_(std::move(colours)) {}
  Kind kind_;
  std::vector<Bgr> colours_;
};

struct MeshStyle {
  /// 1 draws the mesh opaque. Below 1 (and above 0), the mesh's nearest surface is blended over
  /// what is already drawn behind it, `opacity · mesh + (1 − opacity) · behind`, and it hides
  /// what is drawn later behind it: draw opaque meshes first, then translucent ones.
  double opacity = 1.0;
};

struct MarkerStyle {
  Bgr fill = Bgr(40, 40, 220);
  /// Radius of the filled disc, output pixels (> 0).
  double radius_px = 3.0;
  /// Drawn around the disc when set, `outline_px` wide.
  std::optional<Bgr> outline = Bgr(255, 255, 255);
  double outline_px = 1.0;
  /// A marker is drawn when its depth is at most the z-buffer's at its centre plus this, metres:
  /// a small tolerance shows points on a drawn surface and hides those behind it. Infinity (the
  /// default) draws every marker over the meshes.
  double depth_tolerance_m = std::numeric_limits<double>::infinity();
};

class Canvas {
 public:
  /// Triangles closer to the camera's plane than this are not drawn, metres.
  static constexpr double kNearPlaneM = 1e-3;

  /// An output image of `width x height` pixels filled with `background`, seen by `camera`.
  /// Throws `std::invalid_argument` for a size below 1, `supersampling` outside [1, 8], or an
  /// invalid camera (`LookAtCamera::T_camera_world`).
  Canvas(int width, int height, const LookAtCamera& camera, Bgr background = Bgr(255, 255, 255),
         int supersampling = 2, const Light& light = {});

  /// Draws the triangles `faces` over `vertices_world`. Throws `std::invalid_argument` for a face
  /// index out of range, a non-finite vertex, a number of colours that does not match the kind
  /// (1, `V` or `F`), or an opacity outside (0, 1].
  void DrawMesh(const Points3f& vertices_world, const Faces& faces, const MeshColours& colours,
                const MeshStyle& style = {});

  /// Draws a disc at each of `points_world` (farthest first), filtered by
  /// `style.depth_tolerance_m`. Points behind the near plane or off the image are skipped.
  /// Throws `std::invalid_argument` for a non-finite point or a radius that is not positive.
  void DrawMarkers(const Points3f& points_world, const MarkerStyle& style);

  /// Where `p_world` lands, output pixels, and its depth (metres) as the third coordinate; empty
  /// when it lies behind the near plane.
  std::optional<Vec3d> Project(const Vec3d& p_world) const;

  /// The picture at the output size.
  cv::Mat Image() const;
  /// The depth buffer at the drawing size (`supersampling` times the output), `CV_32F`, metres;
  /// infinity where nothing was drawn.
  const cv::Mat& depth() const { return depth_; }

  int width() const { return width_; }
  int height() const { return height_; }
  int supersampling() const { return supersampling_; }

 private:
  /// Rasterises into `colour` and `depth` (the canvas's buffers or a layer of the same size).
  void Rasterise(const Points3f& vertices_world, const Faces& faces, const MeshColours& colours,
                 cv::Mat& colour, cv::Mat& depth) const;

  int width_, height_, supersampling_;
  Eigen::Isometry3d T_camera_world_;
  /// Focal length and principal point at the drawing size, pixels.
  double focal_px_, cx_px_, cy_px_;
  Light light_;
  cv::Mat colour_;
  cv::Mat depth_;
};

}  // namespace toch::viz
