#include "toch/core/raycast.h"

#include <embree3/rtcore.h>
#include <spdlog/spdlog.h>

#include <cmath>
#include <stdexcept>
#include <string>

namespace toch {
namespace {

RTCDevice AsDevice(void* handle) { return static_cast<RTCDevice>(handle); }

void OnEmbreeError(void* /*user*/, RTCError code, const char* message) {
  spdlog::error("embree error {}: {}", static_cast<int>(code), message ? message : "");
}

void ThrowIfDeviceError(RTCDevice device, const char* what) {
  const RTCError code = rtcGetDeviceError(device);
  if (code != RTC_ERROR_NONE) {
    throw std::runtime_error(std::string("embree: ") + what + " failed with error " +
                             std::to_string(static_cast<int>(code)));
  }
}

/// The one place that initialises an `RTCRayHit`: Embree reads `tfar`, `mask`, `flags` and
/// `geomID` and leaves them undefined otherwise.
/// Whether Embree may be asked about `p` (see `kMaxQueryCoordinateM`); false for NaN too.
bool WithinQueryRange(const Vec3f& p) {
  return p.cwiseAbs().maxCoeff() <= kMaxQueryCoordinateM && p.allFinite();
}

RTCRayHit MakeRayHit(const Vec3f& origin, const Vec3f& direction, float t_near, float t_far) {
  RTCRayHit rh;
  rh.ray.org_x = origin.x();
  rh.ray.org_y = origin.y();
  rh.ray.org_z = origin.z();
  rh.ray.dir_x = direction.x();
  rh.ray.dir_y = direction.y();
  rh.ray.dir_z = direction.z();
  rh.ray.tnear = t_near;
  rh.ray.tfar = t_far;
  rh.ray.time = 0.0f;
  rh.ray.mask = 0xFFFFFFFFu;
  rh.ray.id = 0;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  return rh;
}

/// The closest point to `p` on triangle `(a, b, c)`, with its barycentric coordinates `(u, v)` on
/// `b` and `c`, by the Voronoi regions of the triangle's vertices, edges and face.
Vec3f ClosestOnTriangle(const Vec3f& p, const Vec3f& a, const Vec3f& b, const Vec3f& c, float* u,
                        float* v) {
  const Vec3f ab = b - a, ac = c - a, ap = p - a;
  const float d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0.0f && d2 <= 0.0f) {
    *u = 0.0f, *v = 0.0f;
    return a;
  }
  const Vec3f bp = p - b;
  const float d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0.0f && d4 <= d3) {
    *u = 1.0f, *v = 0.0f;
    return b;
  }
  const float vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0f && d1 >= 0.0f && d3 <= 0.0f) {
    const float s = d1 / (d1 - d3);
    *u = s, *v = 0.0f;
    return a + s * ab;
  }
  const Vec3f cp = p - c;
  const float d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0.0f && d5 <= d6) {
    *u = 0.0f, *v = 1.0f;
    return c;
  }
  const float vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0f && d2 >= 0.0f && d6 <= 0.0f) {
    const float s = d2 / (d2 - d6);
    *u = 0.0f, *v = s;
    return a + s * ac;
  }
  const float va = d3 * d6 - d5 * d4;
  if (va <= 0.0f && (d4 - d3) >= 0.0f && (d5 - d6) >= 0.0f) {
    const float s = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    *u = 1.0f - s, *v = s;
    return b + s * (c - b);
  }
  const float denom = 1.0f / (va + vb + vc);
  *u = vb * denom;
  *v = vc * denom;
  return a + *u * ab + *v * ac;
}

struct ClosestQuery {
  const Mesh* mesh;
  ClosestPoint best;
  bool found = false;
};

bool ClosestPointCallback(RTCPointQueryFunctionArguments* args) {
  auto* q = static_cast<ClosestQuery*>(args->userPtr);
  const int f = static_cast<int>(args->primID);
  const auto& V = q->mesh->vertices;
  const auto& F = q->mesh->faces;
  const Vec3f p(args->query->x, args->query->y, args->query->z);
  float u, v;
  const Vec3f c = ClosestOnTriangle(p, V.row(F(f, 0)), V.row(F(f, 1)), V.row(F(f, 2)), &u, &v);
  const float distance = (c - p).norm();
  if (distance < args->query->radius) {
    args->query->radius = distance;
    q->best = ClosestPoint{c, distance, f, u, v};
    q->found = true;
    return true;
  }
  return false;
}

}  // namespace

RayDevice::RayDevice() {
  RTCDevice device = rtcNewDevice(nullptr);
  if (device == nullptr) {
    throw std::runtime_error("embree: cannot create a device (error " +
                             std::to_string(static_cast<int>(rtcGetDeviceError(nullptr))) + ")");
  }
  rtcSetDeviceErrorFunction(device, OnEmbreeError, nullptr);
  device_ = device;
}

RayDevice::~RayDevice() { rtcReleaseDevice(AsDevice(device_)); }

struct RayScene::Impl {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  RTCGeometry geometry = nullptr;
  float* vertex_buffer = nullptr;
  Motion motion = Motion::kStatic;

  ~Impl() {
    if (geometry) rtcReleaseGeometry(geometry);
    if (scene) rtcReleaseScene(scene);
  }
};

RayScene::RayScene(const RayDevice& device, const Mesh& mesh, Motion motion)
    : mesh_(mesh), impl_(std::make_unique<Impl>()) {
  impl_->device = AsDevice(device.handle());
  impl_->motion = motion;
  const bool deformable = motion == Motion::kDeformable;

  impl_->scene = rtcNewScene(impl_->device);
  rtcSetSceneFlags(impl_->scene, deformable ? RTC_SCENE_FLAG_DYNAMIC | RTC_SCENE_FLAG_ROBUST
                                            : RTC_SCENE_FLAG_ROBUST);
  rtcSetSceneBuildQuality(impl_->scene,
                          deformable ? RTC_BUILD_QUALITY_LOW : RTC_BUILD_QUALITY_HIGH);

  impl_->geometry = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_TRIANGLE);
  ThrowIfDeviceError(impl_->device, "rtcNewGeometry");
  rtcSetGeometryBuildQuality(impl_->geometry,
                             deformable ? RTC_BUILD_QUALITY_REFIT : RTC_BUILD_QUALITY_HIGH);
  impl_->vertex_buffer = static_cast<float*>(
      rtcSetNewGeometryBuffer(impl_->geometry, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                              3 * sizeof(float), static_cast<size_t>(mesh.num_vertices())));
  auto* index_buffer = static_cast<unsigned*>(
      rtcSetNewGeometryBuffer(impl_->geometry, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                              3 * sizeof(unsigned), static_cast<size_t>(mesh.num_faces())));
  ThrowIfDeviceError(impl_->device, "rtcSetNewGeometryBuffer");
  std::copy(mesh.vertices.data(), mesh.vertices.data() + mesh.vertices.size(),
            impl_->vertex_buffer);
  UpdateBounds();
  std::copy(mesh.faces.data(), mesh.faces.data() + mesh.faces.size(), index_buffer);

  rtcCommitGeometry(impl_->geometry);
  rtcAttachGeometryByID(impl_->scene, impl_->geometry, 0);
  rtcCommitScene(impl_->scene);
  ThrowIfDeviceError(impl_->device, "rtcCommitScene");
}

RayScene::~RayScene() = default;
RayScene::RayScene(RayScene&&) noexcept = default;

void RayScene::UpdateBounds() {
  bounds_.setEmpty();
  for (int v = 0; v < mesh_.vertices.rows(); ++v) bounds_.extend(mesh_.vertices.row(v).transpose());
}
RayScene& RayScene::operator=(RayScene&&) noexcept = default;

void RayScene::UpdateVertices(const Points3f& vertices) {
  if (impl_->motion != Motion::kDeformable) {
    throw std::logic_error("RayScene::UpdateVertices on a static scene");
  }
  if (vertices.rows() != mesh_.vertices.rows()) {
    throw std::invalid_argument("RayScene::UpdateVertices: " + std::to_string(vertices.rows()) +
                                " vertices given, the scene has " +
                                std::to_string(mesh_.vertices.rows()));
  }
  mesh_.vertices = vertices;
  UpdateBounds();
  std::copy(vertices.data(), vertices.data() + vertices.size(), impl_->vertex_buffer);
  rtcUpdateGeometryBuffer(impl_->geometry, RTC_BUFFER_TYPE_VERTEX, 0);
  rtcCommitGeometry(impl_->geometry);
  rtcCommitScene(impl_->scene);
}

std::optional<RayHit> RayScene::FirstHit(const Vec3f& origin, const Vec3f& direction, float t_near,
                                         float t_far) const {
  if (!WithinQueryRange(origin) || !direction.allFinite()) return std::nullopt;
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRayHit rh = MakeRayHit(origin, direction, t_near, t_far);
  rtcIntersect1(impl_->scene, &context, &rh);
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return std::nullopt;
  const int f = static_cast<int>(rh.hit.primID);
  const auto& V = mesh_.vertices;
  const Vec3f a = V.row(mesh_.faces(f, 0)), b = V.row(mesh_.faces(f, 1)),
              c = V.row(mesh_.faces(f, 2));
  return RayHit{rh.ray.tfar, f, rh.hit.u, rh.hit.v, (b - a).cross(c - a)};
}

bool RayScene::Contains(const Vec3f& point) const {
  // Directions with no simple ratio between their components, so that none of them runs along
  // an axis-aligned edge or face of a typical mesh.
  static const Vec3f kDirections[3] = {Vec3f(0.5773f, 0.5917f, 0.5627f).normalized(),
                                       Vec3f(-0.7071f, 0.3179f, -0.6317f).normalized(),
                                       Vec3f(0.2113f, -0.9191f, 0.3325f).normalized()};
  int inside_votes = 0;
  for (const Vec3f& direction : kDirections) {
    const auto hit = FirstHit(point, direction);
    if (hit && hit->normal.dot(direction) > 0.0f) ++inside_votes;
  }
  return inside_votes >= 2;
}

std::optional<ClosestPoint> RayScene::Closest(const Vec3f& point, float max_distance) const {
  if (!WithinQueryRange(point)) return std::nullopt;
  RTCPointQuery query;
  query.x = point.x();
  query.y = point.y();
  query.z = point.z();
  query.time = 0.0f;
  query.radius = max_distance;
  RTCPointQueryContext context;
  rtcInitPointQueryContext(&context);
  ClosestQuery state{&mesh_, {}, false};
  rtcPointQuery(impl_->scene, &query, &context, ClosestPointCallback, &state);
  if (!state.found) return std::nullopt;
  return state.best;
}

}  // namespace toch
