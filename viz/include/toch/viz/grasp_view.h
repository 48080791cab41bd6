#pragma once

/// Pictures of a hand on an object: what the refiner got right or wrong, at a glance.
///
/// A grasp picture draws the hand opaque in skin colour with its vertices inside the object in
/// red (penetration), the object translucent over it (so that the part of the hand inside shows
/// through), and contact points as markers on top. Everything is in one frame, metres; the
/// object's frame is the natural one (the hand of a held object stands still there).
///
/// `GraspCameras` frames the hand and the object from views around the hand's approach axis, the
/// direction from the object's centre to the hand's: a caller that wants two views of a grasp
/// takes two cameras, one from each side of the fingers.

#include <limits>
#include <opencv2/core.hpp>
#include <vector>

#include "toch/core/mesh.h"
#include "toch/viz/camera.h"
#include "toch/viz/render.h"

namespace toch::viz {

struct GraspStyle {
  Bgr hand = Bgr(120, 160, 225);
  Bgr penetrating = Bgr(30, 30, 230);
  Bgr object = Bgr(190, 150, 110);
  double object_opacity = 0.55;
  MarkerStyle contact{Bgr(60, 180, 40), 3.0, Bgr(255, 255, 255), 1.0,
                      std::numeric_limits<double>::infinity()};
  Bgr background = Bgr(255, 255, 255);
  int supersampling = 2;
};

/// The hand and the object seen by `camera`, `width x height` pixels. `penetrating` flags the
/// hand's vertices inside the object (one per hand vertex, or empty for none); `contacts` are the
/// points to mark (object surface points in contact, say). Throws `std::invalid_argument` when
/// `penetrating` is neither empty nor of the hand's vertex count, and as `Canvas` does.
cv::Mat RenderGrasp(const Mesh& object, const Mesh& hand, const std::vector<bool>& penetrating,
                    const Points3f& contacts, const LookAtCamera& camera, int width, int height,
                    const GraspStyle& style = {});

/// The object around the hand that `GraspCameras` keeps in the picture, metres beyond the hand's
/// bounding sphere (about its vertices' centroid).
inline constexpr double kContextM = 0.02;
/// The azimuth of the first view of `GraspCameras`, radians from the approach axis: the camera
/// stands on the object's side of the hand, off the axis, and sees the palm, the fingers' pads and
/// what reaches into the object through the translucent object.
inline constexpr double kFirstAzimuthRad = 2.356194490192345;  // 135°

/// `num_views` cameras for an image of aspect `aspect` (width over height), with `up` (the
/// object's frame) up in the image, that frame the hand and the object within `kContextM` of it
/// (`FrameLookAt`, fill 0.9). The cameras stand 30° above the plane orthogonal to `up`, at the
/// azimuths `φ_k = kFirstAzimuthRad + k · 360° / num_views` about `up`, measured from the approach
/// axis (the object's centroid to the hand's, projected on that plane). Throws
/// `std::invalid_argument` for `num_views < 1`, an empty mesh or a zero `up`.
std::vector<LookAtCamera> GraspCameras(const Mesh& object, const Mesh& hand, const Vec3d& up,
                                       double aspect, int num_views = 2);

}  // namespace toch::viz
