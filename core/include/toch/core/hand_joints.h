#pragma once

/// The hand's finger joints as anatomy moves them: the axis each joint flexes about, the second
/// axis a digit's base joint abducts about, and the anatomical range of every angle. One
/// definition, shared by the synthetic grasps (replay/hand_anatomy.h) and the fits of observed
/// keypoints (filter/keypoint_fitter.h).
///
/// Each digit (MANO's order: index, middle, pinky, ring, thumb) has three joints `k = 0, 1, 2`
/// (joints `1 + 3·digit + k` of the model): MCP, PIP and DIP for a finger; CMC, MCP and IP for the
/// thumb. In the rest frames of the embedded hand (docs/HAND_MODEL.md: fingers along -x, palm
/// facing -y, thumb on +z):
///   - a finger flexes about +z (the fingertip moves towards -y) and abducts about +y;
///   - the thumb's joint `k` flexes about `(tip - J_k) × (palm - J_k)`, normalised, where `J_k`
///     is its rest joint, `tip` the rest thumb tip and `palm` the point 4 cm below (-y) the
///     midpoint of the index and middle knuckles: positive flexion brings the thumb across the
///     palm (opposition), negative takes it away (extension);
///   - the thumb's CMC abducts about the palmar direction of its metacarpal, `flexion axis ×
///     bone` (the bone from the CMC to the MCP): positive abduction raises the thumb towards the
///     palm's plane (radial abduction, out of the palm's way), negative brings it further in
///     front of the palm (palmar abduction, as it wraps).
///   In the embedded hand the three thumb flexion axes are nearly equal, about
///   (0.43, -0.86, -0.28): flexion sweeps the thumb tip towards the fingers (-x, -z).
/// The articulation `pose[3 + 3j .. 6 + 3j]` of joint `j` is the axis-angle vector
/// `flexion · flexion_axis + abduction · abduction_axis` (abduction 0 beyond the base joint).
/// Precondition: the model's rest frame is the embedded hand's (fingers along -x, palm -y).
///
/// Limits, radians (`FlexionRange`, `AbductionRange`), after the usual active ranges of adult
/// hands, narrowed where the embedded hand's surface would fold:
///
/// | joint | flexion | abduction |
/// |---|---|---|
/// | finger MCP | [-0.30, 1.55] | [-0.30, 0.30] |
/// | finger PIP | [0, 1.75] | |
/// | finger DIP | [0, 1.30] | |
/// | thumb CMC | [-0.80, 1.00] | [-0.60, 0.80] |
/// | thumb MCP | [-0.20, 1.00] | |
/// | thumb IP | [-0.30, 1.30] | |

#include <array>

#include "toch/core/hand_model.h"

namespace toch {

inline constexpr int kNumDigits = 5;
/// The thumb's index among the digits.
inline constexpr int kThumb = 4;
/// The model joint of digit `digit`'s joint `segment` (0 = base).
constexpr int JointOf(int digit, int segment) { return 1 + 3 * digit + segment; }

struct JointRange {
  double min;
  double max;
};
/// The anatomical flexion range of digit `digit`'s joint `segment`, radians.
JointRange FlexionRange(int digit, int segment);
/// The anatomical abduction range of digit `digit`'s base joint, radians.
JointRange AbductionRange(int digit);

/// The flexion and abduction axes of a model's joints, derived once from its rest pose (see the
/// file comment). Unit vectors in the joints' rest frames.
class JointAxes {
 public:
  explicit JointAxes(const HandModel& model);

  const Vec3d& flexion(int digit, int segment) const {
    return flexion_[static_cast<std::size_t>(3 * digit + segment)];
  }
  /// The base joint's abduction axis, orthogonal to its flexion axis.
  const Vec3d& abduction(int digit) const { return abduction_[static_cast<std::size_t>(digit)]; }

 private:
  std::array<Vec3d, 3 * kNumDigits> flexion_;
  std::array<Vec3d, kNumDigits> abduction_;
};

}  // namespace toch
