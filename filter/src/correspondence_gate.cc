#include "toch/filter/correspondence_gate.h"

#include <cmath>

namespace toch::filter {

Status CorrespondenceGateOptions::Validate() const {
  if (!(floor_m > 0.0) || !std::isfinite(floor_m)) {
    return ViolatedConstraint("CorrespondenceGateOptions::floor_m", floor_m, "0 < floor_m < inf");
  }
  if (!(noise_multiple >= 0.0) || !std::isfinite(noise_multiple)) {
    return ViolatedConstraint("CorrespondenceGateOptions::noise_multiple", noise_multiple,
                              "0 <= noise_multiple < inf");
  }
  return Status::Ok();
}

double GateDistance(double surface_noise_m, const CorrespondenceGateOptions& options) {
  return options.floor_m + options.noise_multiple * surface_noise_m;
}

}  // namespace toch::filter
