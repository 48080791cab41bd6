#include "toch/transports/messages.h"

namespace toch::transports {

Eigen::Isometry3d ToIsometry(const ObjectPose& pose) {
  const Eigen::Quaterniond q(pose.q_wxyz[0], pose.q_wxyz[1], pose.q_wxyz[2], pose.q_wxyz[3]);
  Eigen::Isometry3d T_world_object = Eigen::Isometry3d::Identity();
  T_world_object.linear() = q.normalized().toRotationMatrix();
  T_world_object.translation() = Eigen::Vector3d(pose.t[0], pose.t[1], pose.t[2]);
  return T_world_object;
}

std::string_view RefineStatusName(RefineStatus status) {
  switch (status) {
    case RefineStatus::kRefined:
      return "refined";
    case RefineStatus::kPassthrough:
      return "passthrough";
    case RefineStatus::kDegraded:
      return "degraded";
  }
  return "unknown";
}

std::optional<RefineStatus> ParseRefineStatus(std::string_view name) {
  if (name == "refined") return RefineStatus::kRefined;
  if (name == "passthrough") return RefineStatus::kPassthrough;
  if (name == "degraded") return RefineStatus::kDegraded;
  return std::nullopt;
}

}  // namespace toch::transports
