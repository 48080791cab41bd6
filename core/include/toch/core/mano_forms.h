#pragma once

/// The forms in which trackers give MANO's parameters, each converted once to `HandParams`
/// (flat-space axis-angle, MANO's `trans`).
///
/// - **Pose space.** MANO's model files carry `hands_mean`, a mean articulation. With
///   `flat_hand_mean = False` (MANO's and manopth's default), a pose is given relative to it and
///   the mean is added to joints 1-15 before posing: the *mean* space. toch poses in the *flat*
///   space (zero articulation is the flat hand), so a mean-space pose gets `hands_mean` added.
/// - **PCA.** MANO's `hands_components` span the articulation: `articulation = pca ·
///   hands_components[:k]` (k <= K coefficients), in the same pose space as above; the global
///   orientation travels beside them.
/// - **Rotation matrices.** 16 matrices `R_k` (row-major, MANO's joint order), as HaMeR gives:
///   the pose itself, whatever the pose space, converted to axis-angle.
/// - **Translation.** MANO's `trans` is added to the skinned vertices, with the wrist at
///   `J_0(β) + trans`. manopth with `center_idx = 0` instead puts the wrist at `trans`; its
///   `trans` becomes MANO's by subtracting `J_0(β)`.
///
/// Left hands: a model's `data()` is its right form, mirrored for a left hand (`x → −x`, per
/// joint `(x, y, z) → (x, −y, −z)`). So for a left hand the right form's `hands_mean` and
/// `hands_components` are applied mirrored, and its wrist is `J_0(β)` mirrored. For a model read
/// from MANO's own left file these are exactly the left file's mean, components and wrist; for a
/// right model they are the right model's mirrored, which MANO's own left model (fitted
/// separately) matches closely, not exactly.

#include <array>
#include <vector>

#include "toch/core/hand_model.h"
#include "toch/core/status.h"

namespace toch {

enum class PoseSpace {
  /// Zero articulation is the flat hand (`flat_hand_mean = True`); toch's own space.
  kFlat,
  /// Relative to MANO's `hands_mean` (`flat_hand_mean = False`).
  kMean,
};

enum class TransOrigin {
  /// MANO's (and smplx's) convention: `trans` is added to the skinned vertices.
  kMano,
  /// manopth's `center_idx = 0`: the wrist joint is at `trans`.
  kWrist,
};

/// Number of articulation values: 15 joints x 3.
inline constexpr int kNumArticulation = kNumPose - 3;
/// Number of rotation-matrix values: 16 joints x 9, row-major.
inline constexpr int kNumRotationValues = 9 * kNumJoints;

/// The axis-angle pose of 16 rotation matrices (row-major each, MANO's joint order). Each matrix
/// is projected onto the nearest rotation first (through its quaternion). Precondition: each is
/// a rotation up to rounding (the wire's decoder checks it).
std::array<double, kNumPose> PoseFromRotationMatrices(
    const std::array<double, kNumRotationValues>& rotmats);

/// `pose` in the flat space from `pose` in `space`: adds `hands_mean` (mirrored for a left hand)
/// to joints 1-15 when `space` is `kMean`. An error, naming the cure, when the model has no
/// `hands_mean`.
Status PoseToFlatSpace(const HandModel& model, Side side, PoseSpace space,
                       std::array<double, kNumPose>& pose);

/// The pose of PCA coefficients: `global_orient` for joint 0, `pca · hands_components[:k]`
/// (mirrored for a left hand) for joints 1-15, in `space` (then moved to the flat space). An error
/// when the model has no components, or fewer than `pca.size()`.
Status PoseFromPca(const HandModel& model, Side side, PoseSpace space,
                   const std::array<double, 3>& global_orient, const std::vector<double>& pca,
                   std::array<double, kNumPose>& pose);

/// MANO's `trans` of a hand whose `trans` is given with `origin`: `trans − J_0(β)` (mirrored
/// for a left hand) for `kWrist`, itself for `kMano`.
std::array<double, 3> TransToMano(const HandModel& model, const HandParams& params,
                                  TransOrigin origin);

}  // namespace toch
