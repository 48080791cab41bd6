#include "toch/core/metrics.h"

#include <Eigen/LU>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>

namespace toch {
namespace {

constexpr double kMmPerM = 1000.0;
constexpr double kCm3PerM3 = 1e6;

void CheckSameRows(const char* what, Eigen::Index pred_rows, Eigen::Index gt_rows) {
  if (pred_rows == gt_rows && pred_rows > 0) return;
  throw std::invalid_argument(std::string(what) + ": " + std::to_string(pred_rows) +
                              " predicted rows and " + std::to_string(gt_rows) +
                              " ground-truth rows; they must be equal and positive");
}

void ThrowIfInvalid(const Status& status) {
  if (!status.ok()) throw std::invalid_argument(status.message());
}

/// `1000 · (1/N) Σ_i ‖pred_i − gt_i‖`. Precondition: same, positive number of rows.
double MeanDistanceMm(const Points3dRef& pred, const Points3dRef& gt) {
  return kMmPerM * (pred - gt).rowwise().norm().mean();
}

/// `transform` applied to every row of `points`.
Points3d Apply(const Similarity3d& transform, const Points3dRef& points) {
  Points3d out = transform.scale * (points * transform.rotation.transpose());
  out.rowwise() += transform.translation.transpose();
  return out;
}

/// The axis-aligned bounding box of a mesh's vertices, metres.
struct Box {
  Vec3d lo;
  Vec3d hi;
};

Box Bounds(const Mesh& mesh) {
  const Points3d v = mesh.vertices.cast<double>();
  return {v.colwise().minCoeff().transpose(), v.colwise().maxCoeff().transpose()};
}

/// One row of the voxel grid: the centres `(x0 + (i + ½)·h, y, z)` for `i` in `[0, n)`.
struct GridRow {
  double x0;
  double y;
  double z;
  double h;
  int64_t n;

  Vec3f Centre(int64_t i) const {
    return Vec3d(x0 + (static_cast<double>(i) + 0.5) * h, y, z).cast<float>();
  }
  /// The index of the first centre strictly beyond `x`, clamped to `[0, n]`.
  int64_t FirstAfter(double x) const {
    const double i = std::floor((x - x0) / h - 0.5) + 1.0;
    return static_cast<int64_t>(std::clamp(i, 0.0, static_cast<double>(n)));
  }
};

/// Half-open index ranges `[begin, end)` of a row's centres, in increasing order.
using Runs = std::vector<std::pair<int64_t, int64_t>>;

/// The runs of `row`'s centres inside `scene`. The centres between two consecutive surface
/// crossings of the row are all inside or all outside, so `Contains` decides one centre per
/// stretch and a ray along +x finds where the stretch ends: `1 + 4·(crossings + 1)` rays per row
/// whatever its length. The stretch before the first crossing met from `x_outside` (a point of
/// the row outside the mesh's bounding box) is outside.
Runs InsideRuns(const RayScene& scene, const GridRow& row, double x_outside) {
  Runs runs;
  const double x_end = row.x0 + static_cast<double>(row.n) * row.h;
  const auto enter = scene.FirstHit(Vec3d(x_outside, row.y, row.z).cast<float>(), Vec3f::UnitX(),
                                    0.0f, static_cast<float>(x_end - x_outside));
  if (!enter) return runs;
  int64_t i = row.FirstAfter(x_outside + enter->t);
  while (i < row.n) {
    const Vec3f p = row.Centre(i);
    const auto crossing =
        scene.FirstHit(p, Vec3f::UnitX(), 0.0f, static_cast<float>(x_end - p.x()));
    const int64_t end = crossing ? std::max(i + 1, row.FirstAfter(p.x() + crossing->t)) : row.n;
    if (scene.Contains(p)) {
      if (!runs.empty() && runs.back().second == i) {
        runs.back().second = end;
      } else {
        runs.emplace_back(i, end);
      }
    }
    i = end;
  }
  return runs;
}

/// The number of indices in both sets of runs.
int64_t CountCommon(const Runs& a, const Runs& b) {
  int64_t count = 0;
  size_t ia = 0, ib = 0;
  while (ia < a.size() && ib < b.size()) {
    count += std::max<int64_t>(
        0, std::min(a[ia].second, b[ib].second) - std::max(a[ia].first, b[ib].first));
    if (a[ia].second < b[ib].second) {
      ++ia;
    } else {
      ++ib;
    }
  }
  return count;
}

/// The second finite difference `x_{t+1} − 2·x_t + x_{t−1}` of a sequence, metres per frame².
Points3d Acceleration(const std::vector<Points3d>& x, size_t t) {
  return x[t + 1] - 2.0 * x[t] + x[t - 1];
}

void CheckSequence(const char* what, const std::vector<Points3d>& sequence) {
  if (sequence.size() < 3) {
    throw std::invalid_argument(std::string(what) + ": " + std::to_string(sequence.size()) +
                                " frames; at least 3 are needed for an acceleration");
  }
  for (const Points3d& frame : sequence) {
    CheckSameRows(what, frame.rows(), sequence.front().rows());
  }
}

}  // namespace

double MpjpeMm(const Points3dRef& pred, const Points3dRef& gt) {
  CheckSameRows("MpjpeMm", pred.rows(), gt.rows());
  return MeanDistanceMm(pred, gt);
}

Similarity3d AlignSimilarity(const Points3dRef& pred, const Points3dRef& gt) {
  CheckSameRows("AlignSimilarity", pred.rows(), gt.rows());
  const auto n = static_cast<double>(pred.rows());
  const Eigen::RowVector3d mu_pred = pred.colwise().mean();
  const Eigen::RowVector3d mu_gt = gt.colwise().mean();
  const Points3d p = pred.rowwise() - mu_pred;
  const Points3d g = gt.rowwise() - mu_gt;
  const double var_pred = p.squaredNorm() / n;

  Similarity3d gt_S_pred;
  if (!(var_pred > 0.0)) {
    gt_S_pred.scale = 0.0;
    gt_S_pred.translation = mu_gt.transpose();
    return gt_S_pred;
  }
  const Eigen::Matrix3d sigma = g.transpose() * p / n;
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(sigma, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Vec3d s = Vec3d::Ones();
  if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0.0) s.z() = -1.0;
  gt_S_pred.rotation = svd.matrixU() * s.asDiagonal() * svd.matrixV().transpose();
  gt_S_pred.scale = svd.singularValues().dot(s) / var_pred;
  gt_S_pred.translation =
      mu_gt.transpose() - gt_S_pred.scale * gt_S_pred.rotation * mu_pred.transpose();
  return gt_S_pred;
}

double PaMpjpeMm(const Points3dRef& pred, const Points3dRef& gt) {
  CheckSameRows("PaMpjpeMm", pred.rows(), gt.rows());
  return MeanDistanceMm(Apply(AlignSimilarity(pred, gt), pred), gt);
}

double MpvpeMm(const Points3f& pred, const Points3f& gt) {
  CheckSameRows("MpvpeMm", pred.rows(), gt.rows());
  return MeanDistanceMm(pred.cast<double>(), gt.cast<double>());
}

double PaMpvpeMm(const Points3f& pred, const Points3f& gt) {
  CheckSameRows("PaMpvpeMm", pred.rows(), gt.rows());
  const Points3d pred_d = pred.cast<double>();
  const Points3d gt_d = gt.cast<double>();
  return MeanDistanceMm(Apply(AlignSimilarity(pred_d, gt_d), pred_d), gt_d);
}

Status IntersectionVolumeOptions::Validate() const {
  if (std::isfinite(voxel_size_m) && voxel_size_m > 0.0) return Status::Ok();
  return ViolatedConstraint("IntersectionVolumeOptions::voxel_size_m", voxel_size_m,
                            "voxel_size_m > 0 and finite");
}

double IntersectionVolumeCm3(const RayScene& a, const RayScene& b,
                             const IntersectionVolumeOptions& options) {
  ThrowIfInvalid(options.Validate());
  if (a.mesh().num_faces() == 0 || b.mesh().num_faces() == 0) return 0.0;
  const Box box_a = Bounds(a.mesh()), box_b = Bounds(b.mesh());
  const Vec3d lo = box_a.lo.cwiseMax(box_b.lo);
  const Vec3d hi = box_a.hi.cwiseMin(box_b.hi);
  if ((hi.array() <= lo.array()).any()) return 0.0;

  const double h = options.voxel_size_m;
  const Eigen::Array3d cells = ((hi - lo) / h).array().ceil();
  const auto ny = static_cast<int64_t>(cells.y());
  const auto nz = static_cast<int64_t>(cells.z());
  // A ray origin on every row strictly outside both meshes' boxes.
  const double x_outside = std::min(box_a.lo.x(), box_b.lo.x()) - h;

  int64_t count = 0;
  for (int64_t k = 0; k < nz; ++k) {
    for (int64_t j = 0; j < ny; ++j) {
      const GridRow row{lo.x(), lo.y() + (static_cast<double>(j) + 0.5) * h,
                        lo.z() + (static_cast<double>(k) + 0.5) * h, h,
                        static_cast<int64_t>(cells.x())};
      const Runs runs_a = InsideRuns(a, row, x_outside);
      if (runs_a.empty()) continue;
      count += CountCommon(runs_a, InsideRuns(b, row, x_outside));
    }
  }
  return static_cast<double>(count) * h * h * h * kCm3PerM3;
}

Status ContactOptions::Validate() const {
  if (std::isfinite(max_distance_m) && max_distance_m >= 0.0) return Status::Ok();
  return ViolatedConstraint("ContactOptions::max_distance_m", max_distance_m,
                            "max_distance_m >= 0 and finite");
}

std::vector<uint8_t> ContactMap(const TochField& field, const ContactOptions& options) {
  ThrowIfInvalid(options.Validate());
  if (field.d.size() != field.size()) {
    throw std::invalid_argument("ContactMap: the field has " + std::to_string(field.size()) +
                                " flags but " + std::to_string(field.d.size()) + " distances");
  }
  // Compared in the field's precision, so that a distance stored as exactly the threshold's
  // `float` is in contact.
  const auto max_distance = static_cast<float>(options.max_distance_m);
  std::vector<uint8_t> contact(field.c.size(), 0);
  for (int i = 0; i < field.size(); ++i) {
    contact[i] = field.c[i] != 0 && std::abs(field.d(i)) <= max_distance;
  }
  return contact;
}

std::optional<double> ContactIouPercent(const std::vector<uint8_t>& a,
                                        const std::vector<uint8_t>& b) {
  if (a.size() != b.size()) {
    throw std::invalid_argument("ContactIouPercent: maps of " + std::to_string(a.size()) + " and " +
                                std::to_string(b.size()) + " points");
  }
  int64_t intersection = 0, union_size = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    const bool in_a = a[i] != 0, in_b = b[i] != 0;
    intersection += in_a && in_b;
    union_size += in_a || in_b;
  }
  if (union_size == 0) return std::nullopt;
  return 100.0 * static_cast<double>(intersection) / static_cast<double>(union_size);
}

PenetrationDepth ComputePenetrationDepth(const Points3f& hand_vertices, const RayScene& object) {
  PenetrationDepth result;
  if (object.mesh().num_faces() == 0) return result;
  const Box box = Bounds(object.mesh());
  double sum_mm = 0.0;
  for (Eigen::Index i = 0; i < hand_vertices.rows(); ++i) {
    const Vec3f v = hand_vertices.row(i).transpose();
    const Vec3d vd = v.cast<double>();
    const bool in_box =
        (vd.array() >= box.lo.array()).all() && (vd.array() <= box.hi.array()).all();
    if (!in_box || !object.Contains(v)) continue;
    const auto closest = object.Closest(v);
    if (!closest) continue;
    const double depth_mm = kMmPerM * static_cast<double>(closest->distance);
    result.max_mm = std::max(result.max_mm, depth_mm);
    sum_mm += depth_mm;
    ++result.num_penetrating;
  }
  if (result.num_penetrating > 0) result.mean_mm = sum_mm / result.num_penetrating;
  return result;
}

double AccelerationErrorMmPerFrameSq(const std::vector<Points3d>& pred,
                                     const std::vector<Points3d>& gt) {
  CheckSequence("AccelerationErrorMmPerFrameSq", pred);
  CheckSequence("AccelerationErrorMmPerFrameSq", gt);
  if (pred.size() != gt.size()) {
    throw std::invalid_argument("AccelerationErrorMmPerFrameSq: " + std::to_string(pred.size()) +
                                " predicted frames and " + std::to_string(gt.size()) +
                                " ground-truth frames");
  }
  CheckSameRows("AccelerationErrorMmPerFrameSq", pred.front().rows(), gt.front().rows());
  double sum_mm = 0.0;
  for (size_t t = 1; t + 1 < pred.size(); ++t) {
    sum_mm += MeanDistanceMm(Acceleration(pred, t), Acceleration(gt, t));
  }
  return sum_mm / static_cast<double>(pred.size() - 2);
}

double JitterMmPerFrameSq(const std::vector<Points3d>& sequence) {
  CheckSequence("JitterMmPerFrameSq", sequence);
  double sum_mm = 0.0;
  for (size_t t = 1; t + 1 < sequence.size(); ++t) {
    sum_mm += kMmPerM * Acceleration(sequence, t).rowwise().norm().mean();
  }
  return sum_mm / static_cast<double>(sequence.size() - 2);
}

}  // namespace toch
