#pragma once

/// Evaluation metrics of hand-object tracking (TOCH, Zhou et al., ECCV 2022, Section 4.2, and the
/// quantities its peers report).
///
/// Inputs are in metres, as everywhere in toch; every result carries its unit in its name (`Mm`,
/// `Cm3`, `Percent`). Point sets of one call are in one common frame. Sizes that do not match are
/// a caller's bug and throw `std::invalid_argument`; options are checked by their `Validate()`,
/// which the metric calls and turns into `std::invalid_argument` as well. Results that can be
/// undefined for valid input (the IoU of two empty contact maps) are `std::optional`.
///
/// Position errors are accumulated in `double` whatever the input's precision.

#include <cstdint>
#include <optional>
#include <vector>

#include "toch/core/field.h"
#include "toch/core/raycast.h"
#include "toch/core/status.h"
#include "toch/core/types.h"

namespace toch {

/// `N x 3` points in double precision, one per row, metres (joints, keypoints).
using Points3d = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
/// A read-only view of any row-major `N x 3` double matrix, fixed-size (the 21 keypoints of
/// `HandModel`) or dynamic, without a copy.
using Points3dRef = Eigen::Ref<const Points3d>;

// --- Joint and vertex position errors --------------------------------------------------------

/// Mean per-joint position error, millimetres:
///
///   MPJPE = 1000 · (1/N) Σ_i ‖pred_i − gt_i‖₂,
///
/// with `pred` and `gt` in metres, in the same frame and the same joint order (for the 21
/// keypoints, either MANO's order or the dataset's, but the same for both).
/// Precondition: same number of rows, at least one.
double MpjpeMm(const Points3dRef& pred, const Points3dRef& gt);

/// A similarity transform `x ↦ scale · rotation · x + translation`.
struct Similarity3d {
  double scale = 1.0;
  /// A proper rotation: orthonormal with determinant +1.
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  /// Metres.
  Vec3d translation = Vec3d::Zero();

  Vec3d operator*(const Vec3d& x) const { return scale * (rotation * x) + translation; }
};

/// The similarity `gt_S_pred` that maps `pred` onto `gt` in the least-squares sense,
///
///   argmin_{s > 0, R ∈ SO(3), t} Σ_i ‖s·R·pred_i + t − gt_i‖²,
///
/// in closed form (Umeyama, PAMI 1991). With `μ_p`, `μ_g` the centroids, `σ_p² = (1/N) Σ ‖pred_i −
/// μ_p‖²` and the cross-covariance `Σ = (1/N) Σ_i (gt_i − μ_g)(pred_i − μ_p)ᵀ = U·D·Vᵀ` (SVD):
///
///   S = diag(1, 1, sign(det U · det V)),   R = U·S·Vᵀ,   s = tr(D·S) / σ_p²,   t = μ_g − s·R·μ_p.
///
/// `S` keeps `R` a rotation when the best orthogonal map would be a reflection (a mirrored
/// prediction is not aligned by mirroring it). When all `pred` points coincide (`σ_p² = 0`) every
/// rotation is optimal and the minimiser collapses them onto `μ_g`: the result is then `s = 0`,
/// `R = I`, `t = μ_g`. Precondition: same number of rows, at least one.
Similarity3d AlignSimilarity(const Points3dRef& pred, const Points3dRef& gt);

/// Procrustes-aligned MPJPE (PA-MPJPE), millimetres: the MPJPE of `AlignSimilarity(pred, gt)`
/// applied to `pred`. It measures articulation only, free of global scale, rotation and
/// translation (HO-3D's protocol). Precondition: as `MpjpeMm`.
double PaMpjpeMm(const Points3dRef& pred, const Points3dRef& gt);

/// Mean per-vertex position error, millimetres: `MpjpeMm` over mesh vertices (the same topology
/// in both), `1000 · (1/V) Σ_i ‖pred_i − gt_i‖₂`. Precondition: same number of rows, at least one.
double MpvpeMm(const Points3f& pred, const Points3f& gt);

/// Procrustes-aligned MPVPE (PA-MPVPE), millimetres, as `PaMpjpeMm` over mesh vertices.
/// Precondition: as `MpvpeMm`.
double PaMpvpeMm(const Points3f& pred, const Points3f& gt);

// --- Intersection volume ---------------------------------------------------------------------

struct IntersectionVolumeOptions {
  /// Edge of the cubic voxels, metres. The volume's error is of the order of the surface of the
  /// intersection times half the pitch; GraspTTA uses 1 cm, which is coarse for a hand.
  double voxel_size_m = 0.001;

  /// `voxel_size_m` must be positive and finite.
  Status Validate() const;
};

/// The intersection volume (IV) of two closed meshes, cubic centimetres:
///
///   IV = 10⁶ · h³ · #{ voxel centres x : x inside `a` and x inside `b` },
///
/// over a grid of pitch `h = voxel_size_m` anchored at the minimum corner of the overlap of the
/// two meshes' bounding boxes. Zero when the boxes do not overlap. Symmetric in `a` and `b`.
///
/// The grid is walked row by row along x. Along a row the inside/outside state of a mesh changes
/// only where the row crosses its surface, so one `RayScene::Contains` decides every centre
/// between two consecutive crossings, and a ray along +x finds the next crossing. A row costs
/// about four rays per crossing and mesh, not three per voxel; rows that miss `a` skip `b`. A
/// hand-sized overlap at 1 mm takes tens of milliseconds on one core. A crossing that a ray misses
/// (one grazing an edge) extends the state of the centre before it up to the next crossing found.
/// Pass the object as `a`: for a grasp it fills most of the overlap box's rows.
///
/// Precondition: both meshes are closed and outward-oriented, in the same frame.
/// Throws `std::invalid_argument` for invalid options.
double IntersectionVolumeCm3(const RayScene& a, const RayScene& b,
                             const IntersectionVolumeOptions& options = {});

// --- Contact ---------------------------------------------------------------------------------

struct ContactOptions {
  /// An object point is in contact when its correspondence lies within this distance of the hand
  /// along the normal, `|d| ≤ max_distance_m`, metres (TOCH: 2 mm).
  double max_distance_m = 0.002;

  /// `max_distance_m` must be non-negative and finite.
  Status Validate() const;
};

/// The contact map of a field: `contact_i = 1` iff `c_i = 1` and `|d_i| ≤ max_distance_m`, else 0.
/// One flag per object point, in the field's order. Throws `std::invalid_argument` for invalid
/// options.
std::vector<uint8_t> ContactMap(const TochField& field, const ContactOptions& options = {});

/// Contact IoU (C-IoU) of two contact maps over the same object points, percent:
///
///   C-IoU = 100 · |A ∩ B| / |A ∪ B|,
///
/// where a map is the set of its points with a nonzero flag. Identical nonempty maps give 100,
/// disjoint ones 0. When both maps are empty the ratio is 0/0 and the result is `std::nullopt`:
/// a frame without contact in either map carries no information on contact, and scoring it 100
/// would reward sequences where the hand is far from the object, 0 would penalise correctly
/// predicted non-contact. Averages over a sequence skip such frames, as peers do.
/// Precondition: same size.
std::optional<double> ContactIouPercent(const std::vector<uint8_t>& a,
                                        const std::vector<uint8_t>& b);

// --- Penetration -----------------------------------------------------------------------------

/// How deep the hand's vertices reach into the object.
struct PenetrationDepth {
  /// The largest depth, millimetres; 0 when no vertex penetrates.
  double max_mm = 0.0;
  /// The mean depth over the penetrating vertices only, millimetres; 0 when none does.
  double mean_mm = 0.0;
  /// The number of hand vertices inside the object.
  int num_penetrating = 0;
};

/// The penetration of `hand_vertices` (metres) into `object`: a vertex `v` penetrates when it is
/// inside the object (`RayScene::Contains`); its depth is then its distance to the object's
/// surface, `min_{x ∈ ∂O} ‖v − x‖` (`RayScene::Closest`). Vertices outside contribute nothing,
/// so the mean is over the penetrating vertices. Precondition: the object's mesh is closed and
/// outward-oriented, in the hand's frame.
PenetrationDepth ComputePenetrationDepth(const Points3f& hand_vertices, const RayScene& object);

// --- Temporal smoothness ---------------------------------------------------------------------

/// Acceleration error as SmoothNet (Zeng et al., ECCV 2022) and VIBE report it, in
/// millimetres per frame²: with the second finite difference `a_t = x_{t+1} − 2·x_t + x_{t−1}`,
///
///   Accel = 1000 · (1 / ((T−2)·N)) Σ_{t=1}^{T−2} Σ_i ‖a_t,i(pred) − a_t,i(gt)‖₂,
///
/// for `T` frames of `N` joints (or vertices) in metres, sampled at the frame rate; multiply by
/// fps² for mm/s². Precondition: `pred` and `gt` have the same number of frames `T ≥ 3`, and every
/// frame the same number of rows `N ≥ 1`.
double AccelerationErrorMmPerFrameSq(const std::vector<Points3d>& pred,
                                     const std::vector<Points3d>& gt);

/// Jitter of one sequence, millimetres per frame²: the mean norm of its acceleration,
///
///   Jitter = 1000 · (1 / ((T−2)·N)) Σ_{t=1}^{T−2} Σ_i ‖x_{t+1,i} − 2·x_{t,i} + x_{t−1,i}‖₂,
///
/// that is, the acceleration error against a sequence moving at constant velocity. It is in the
/// unit this product reports for `AccelerationErrorMmPerFrameSq` (mm/frame², as SmoothNet), so the
/// two compare directly; some works define jitter on the third difference (jerk) instead, which is
/// not this. Zero for any sequence at constant velocity. Precondition: `T ≥ 3` frames of the same
/// number of rows `N ≥ 1`.
double JitterMmPerFrameSq(const std::vector<Points3d>& sequence);

}  // namespace toch
