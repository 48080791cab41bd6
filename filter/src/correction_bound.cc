#include "toch/filter/correction_bound.h"

#include <cassert>
#include <cmath>

#include "toch/core/metrics.h"
#include "toch/core/so3.h"

namespace toch::filter {

Status CorrectionBoundOptions::Validate() const {
  if (!(floor_m > 0.0) || !std::isfinite(floor_m)) {
    return ViolatedConstraint("CorrectionBoundOptions::floor_m", floor_m, "0 < floor_m < inf");
  }
  if (!(noise_multiple >= 0.0) || !std::isfinite(noise_multiple)) {
    return ViolatedConstraint("CorrectionBoundOptions::noise_multiple", noise_multiple,
                              "0 <= noise_multiple < inf");
  }
  if (!(wrist_lever_m >= 0.0) || !std::isfinite(wrist_lever_m)) {
    return ViolatedConstraint("CorrectionBoundOptions::wrist_lever_m", wrist_lever_m,
                              "0 <= wrist_lever_m < inf");
  }
  if (!(finger_lever_m >= 0.0) || !std::isfinite(finger_lever_m)) {
    return ViolatedConstraint("CorrectionBoundOptions::finger_lever_m", finger_lever_m,
                              "0 <= finger_lever_m < inf");
  }
  return Status::Ok();
}

double AllowedCorrection(double surface_noise_m, const CorrectionBoundOptions& options) {
  return options.floor_m + options.noise_multiple * surface_noise_m;
}

HandParams BlendHands(const HandParams& from, const HandParams& to, double alpha) {
  assert(alpha >= 0.0 && alpha <= 1.0);
  HandParams out = from;
  for (int j = 0; j < kNumJoints; ++j) {
    const Eigen::Map<const Eigen::Vector3d> a(from.pose.data() + 3 * j);
    const Eigen::Map<const Eigen::Vector3d> b(to.pose.data() + 3 * j);
    const Eigen::Matrix3d Ra = so3::Exp(a);
    const Eigen::Matrix3d R = Ra * so3::Exp(alpha * so3::Log(Ra.transpose() * so3::Exp(b)));
    Eigen::Map<Eigen::Vector3d>(out.pose.data() + 3 * j) = so3::Log(R);
  }
  for (int i = 0; i < 3; ++i) out.trans[i] = from.trans[i] + alpha * (to.trans[i] - from.trans[i]);
  for (int i = 0; i < kNumBetas; ++i) {
    out.betas[i] = from.betas[i] + alpha * (to.betas[i] - from.betas[i]);
  }
  return out;
}

BoundedCorrection BoundCorrection(const SkinningModel& skinning, const HandParams& tracked,
                                  const HandParams& refined, double allowed_m) {
  BoundedCorrection out;
  out.hand = refined;
  out.size_m =
      1e-3 * MpjpeMm(skinning.ComputeKeypoints(refined), skinning.ComputeKeypoints(tracked));
  if (out.size_m > allowed_m) {
    out.scale = allowed_m / out.size_m;
    out.hand = BlendHands(tracked, refined, out.scale);
  }
  return out;
}

}  // namespace toch::filter
