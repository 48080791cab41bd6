#include "toch/core/hand_joints.h"

namespace toch {

JointRange FlexionRange(int digit, int segment) {
  static constexpr std::array<JointRange, 3> kFinger = {{{-0.30, 1.55}, {0.0, 1.75}, {0.0, 1.30}}};
  static constexpr std::array<JointRange, 3> kThumbRange = {
      {{-0.80, 1.00}, {-0.20, 1.00}, {-0.30, 1.30}}};
  return digit == kThumb ? kThumbRange[static_cast<std::size_t>(segment)]
                         : kFinger[static_cast<std::size_t>(segment)];
}

JointRange AbductionRange(int digit) {
  return digit == kThumb ? JointRange{-0.60, 0.80} : JointRange{-0.30, 0.30};
}

JointAxes::JointAxes(const HandModel& model) {
  const PosedHand posed = model.Pose(HandParams{});
  const Vec3d palm_target =
      0.5 * (posed.keypoints.row(1) + posed.keypoints.row(4)).transpose() + Vec3d(0, -0.04, 0);
  const Vec3d thumb_tip = posed.keypoints.row(16).transpose();
  for (int d = 0; d < kNumDigits; ++d) {
    for (int k = 0; k < 3; ++k) {
      Vec3d& axis = flexion_[static_cast<std::size_t>(3 * d + k)];
      if (d != kThumb) {
        axis = Vec3d::UnitZ();
        continue;
      }
      const Vec3d joint = posed.keypoints.row(JointOf(kThumb, k)).transpose();
      axis = (thumb_tip - joint).cross(palm_target - joint).normalized();
    }
    abduction_[static_cast<std::size_t>(d)] = Vec3d::UnitY();
  }
  const Vec3d metacarpal =
      (posed.keypoints.row(JointOf(kThumb, 1)) - posed.keypoints.row(JointOf(kThumb, 0)))
          .transpose();
  abduction_[kThumb] = flexion(kThumb, 0).cross(metacarpal).normalized();
}

}  // namespace toch
