#include "toch/replay/grasp_taxonomy.h"

#include <string>

namespace toch::replay {

const std::array<GraspType, kNumGraspTypes>& AllGraspTypes() {
  static const std::array<GraspType, kNumGraspTypes> kAll = {
      GraspType::kLargeWrap, GraspType::kMediumWrap, GraspType::kPowerSphere,
      GraspType::kPrecisionTripod, GraspType::kPinch, GraspType::kLateral,
      GraspType::kHook, GraspType::kPalmSupport};
  return kAll;
}

const char* GraspTypeName(GraspType type) {
  switch (type) {
    case GraspType::kLargeWrap:
      return "large_wrap";
    case GraspType::kMediumWrap:
      return "medium_wrap";
    case GraspType::kPowerSphere:
      return "power_sphere";
    case GraspType::kPrecisionTripod:
      return "precision_tripod";
    case GraspType::kPinch:
      return "pinch";
    case GraspType::kLateral:
      return "lateral";
    case GraspType::kHook:
      return "hook";
    case GraspType::kPalmSupport:
      return "palm_support";
  }
  return "unknown";
}

std::optional<GraspType> ParseGraspType(std::string_view name) {
  for (GraspType type : AllGraspTypes()) {
    if (name == GraspTypeName(type)) return type;
  }
  return std::nullopt;
}

bool RequiresPalm(GraspType type) {
  return type == GraspType::kLargeWrap || type == GraspType::kMediumWrap ||
         type == GraspType::kPowerSphere || type == GraspType::kPalmSupport;
}

bool RequiresForceClosure(GraspType type) { return type != GraspType::kPalmSupport; }

Status GraspTypeOptions::Validate(const char* name) const {
  const std::string type = std::string("GraspTypeOptions(") + name + ")::";
  if (!(weight >= 0.0 && weight <= 1e6)) {
    return ViolatedConstraint(type + "weight", weight, "in [0, 1e6]");
  }
  if (!(min_thickness_m >= 0.0)) {
    return ViolatedConstraint(type + "min_thickness_m", min_thickness_m, ">= 0");
  }
  if (!(max_thickness_m > min_thickness_m && max_thickness_m <= 1.0)) {
    return ViolatedConstraint(type + "max_thickness_m", max_thickness_m,
                              "min_thickness_m < max_thickness_m <= 1");
  }
  return Status::Ok();
}

std::array<GraspTypeOptions, kNumGraspTypes> DefaultGraspTypeOptions() {
  return {{
      {0.18, 0.045, 0.11},   // large_wrap
      {0.18, 0.015, 0.05},   // medium_wrap
      {0.12, 0.04, 0.11},    // power_sphere
      {0.12, 0.015, 0.08},   // precision_tripod
      {0.12, 0.005, 0.06},   // pinch
      {0.10, 0.005, 0.035},  // lateral
      {0.08, 0.008, 0.05},   // hook
      {0.10, 0.03, 0.25},    // palm_support
  }};
}

}  // namespace toch::replay
