#include "toch/core/mano_forms.h"

#include <string>

namespace toch {
namespace {

/// The per-joint mirror of axis-angle values: `(x, y, z) → (x, −y, −z)`, as `Mirrored` does.
double MirrorSign(Side side, int component) {
  return side == Side::kLeft && component % 3 != 0 ? -1.0 : 1.0;
}

}  // namespace

std::array<double, kNumPose> PoseFromRotationMatrices(
    const std::array<double, kNumRotationValues>& rotmats) {
  std::array<double, kNumPose> pose{};
  for (int k = 0; k < kNumJoints; ++k) {
    const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> R(rotmats.data() + 9 * k);
    const Eigen::AngleAxisd axis_angle(Eigen::Quaterniond(Eigen::Matrix3d(R)).normalized());
    const Eigen::Vector3d v = axis_angle.angle() * axis_angle.axis();
    for (int a = 0; a < 3; ++a) pose[3 * k + a] = v[a];
  }
  return pose;
}

Status PoseToFlatSpace(const HandModel& model, Side side, PoseSpace space,
                       std::array<double, kNumPose>& pose) {
  if (space == PoseSpace::kFlat) return Status::Ok();
  const Eigen::VectorXd& mean = model.data().hands_mean;
  if (mean.size() != kNumArticulation) {
    return Status::Error(
        "pose_space 'mean' needs MANO's hands_mean, and this hand model has none; send the pose "
        "in the flat space (pose_space 'flat', hands_mean added), or use a model imported from "
        "MANO's own file (toch hand import-mano keeps hands_mean)");
  }
  for (int i = 0; i < kNumArticulation; ++i) pose[3 + i] += MirrorSign(side, i) * mean[i];
  return Status::Ok();
}

Status PoseFromPca(const HandModel& model, Side side, PoseSpace space,
                   const std::array<double, 3>& global_orient, const std::vector<double>& pca,
                   std::array<double, kNumPose>& pose) {
  const Eigen::MatrixXd& components = model.data().hands_components;
  if (components.size() == 0) {
    return Status::Error(
        "pca needs MANO's hands_components, and this hand model has none; send pose or rotmats, "
        "or use a model imported from MANO's own file (toch hand import-mano keeps them)");
  }
  if (static_cast<Eigen::Index>(pca.size()) > components.rows()) {
    return Status::Error("pca has " + std::to_string(pca.size()) +
                         " coefficients, but the hand model has " +
                         std::to_string(components.rows()) + " components");
  }
  pose.fill(0.0);
  for (int a = 0; a < 3; ++a) pose[a] = global_orient[a];
  for (size_t c = 0; c < pca.size(); ++c) {
    for (int i = 0; i < kNumArticulation; ++i) {
      pose[3 + i] += MirrorSign(side, i) * pca[c] * components(static_cast<Eigen::Index>(c), i);
    }
  }
  return PoseToFlatSpace(model, side, space, pose);
}

std::array<double, 3> TransToMano(const HandModel& model, const HandParams& params,
                                  TransOrigin origin) {
  if (origin == TransOrigin::kMano) return params.trans;
  Eigen::Vector3d wrist = model.RestWrist(params.betas);
  if (params.side == Side::kLeft) wrist.x() = -wrist.x();
  return {params.trans[0] - wrist.x(), params.trans[1] - wrist.y(), params.trans[2] - wrist.z()};
}

}  // namespace toch
