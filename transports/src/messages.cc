#include "toch/transports/messages.h"

namespace toch::transports {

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
