#include "toch/viz/grasp_view.h"

#include <cmath>
#include <stdexcept>
#include <string>

namespace toch::viz {

cv::Mat RenderGrasp(const Mesh& object, const Mesh& hand, const std::vector<bool>& penetrating,
                    const Points3f& contacts, const LookAtCamera& camera, int width, int height,
                    const GraspStyle& style) {
  if (!penetrating.empty() && static_cast<int>(penetrating.size()) != hand.num_vertices()) {
    throw std::invalid_argument("RenderGrasp: " + std::to_string(penetrating.size()) +
                                " penetration flags for a hand of " +
                                std::to_string(hand.num_vertices()) + " vertices");
  }
  Canvas canvas(width, height, camera, style.background, style.supersampling);
  std::vector<Bgr> colours(static_cast<std::size_t>(hand.num_vertices()), style.hand);
  for (std::size_t i = 0; i < penetrating.size(); ++i) {
    if (penetrating[i]) colours[i] = style.penetrating;
  }
  canvas.DrawMesh(hand.vertices, hand.faces, MeshColours::PerVertex(std::move(colours)));
  canvas.DrawMesh(object.vertices, object.faces, MeshColours::Uniform(style.object),
                  MeshStyle{style.object_opacity});
  if (contacts.rows() > 0) canvas.DrawMarkers(contacts, style.contact);
  return canvas.Image();
}

std::vector<LookAtCamera> GraspCameras(const Mesh& object, const Mesh& hand, const Vec3d& up,
                                       double aspect, int num_views) {
  if (num_views < 1) {
    throw std::invalid_argument("GraspCameras: num_views = " + std::to_string(num_views) +
                                " must be at least 1");
  }
  if (object.num_vertices() == 0 || hand.num_vertices() == 0) {
    throw std::invalid_argument("GraspCameras: the object or the hand has no vertices");
  }
  if (!up.allFinite() || up.norm() == 0.0) {
    throw std::invalid_argument("GraspCameras: `up` is zero or not finite");
  }
  const Vec3d z = up.normalized();
  const Vec3d object_centre = object.vertices.cast<double>().colwise().mean().transpose();
  const Vec3d hand_centre = hand.vertices.cast<double>().colwise().mean().transpose();
  // The approach axis in the plane orthogonal to `up`; any horizontal axis when it is vertical.
  Vec3d a = hand_centre - object_centre;
  a -= a.dot(z) * z;
  if (a.norm() < 1e-9) a = z.unitOrthogonal();
  a.normalize();
  const Vec3d b = z.cross(a);
  // The hand, and the object within kContextM of the hand's bounding sphere.
  const double reach = (hand.vertices.cast<double>().rowwise() - hand_centre.transpose())
                           .rowwise()
                           .norm()
                           .maxCoeff() +
                       kContextM;
  Points3f framed(object.num_vertices() + hand.num_vertices(), 3);
  framed.topRows(hand.num_vertices()) = hand.vertices;
  Eigen::Index n = hand.num_vertices();
  for (int i = 0; i < object.num_vertices(); ++i) {
    if ((object.vertices.row(i).cast<double>().transpose() - hand_centre).norm() <= reach) {
      framed.row(n++) = object.vertices.row(i);
    }
  }
  framed.conservativeResize(n, 3);
  constexpr double kPi = 3.14159265358979323846;
  const double elevation = kPi / 6.0;
  std::vector<LookAtCamera> cameras;
  for (int k = 0; k < num_views; ++k) {
    const double azimuth = kFirstAzimuthRad + 2.0 * kPi * k / num_views;
    const Vec3d towards_camera =
        std::cos(elevation) * (std::cos(azimuth) * a + std::sin(azimuth) * b) +
        std::sin(elevation) * z;
    cameras.push_back(FrameLookAt(framed, -towards_camera, z, aspect, 0.9));
  }
  return cameras;
}

}  // namespace toch::viz
