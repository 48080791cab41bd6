#include "toch/filter/field_fusion.h"

#include <cassert>
#include <cmath>

namespace toch::filter {

Status FieldFusionOptions::Validate() const {
  if (!(network_sigma_m > 0.0) || !std::isfinite(network_sigma_m)) {
    return ViolatedConstraint("FieldFusionOptions::network_sigma_m", network_sigma_m,
                              "0 < network_sigma_m < inf");
  }
  if (!(wrist_lever_m >= 0.0) || !std::isfinite(wrist_lever_m)) {
    return ViolatedConstraint("FieldFusionOptions::wrist_lever_m", wrist_lever_m,
                              "0 <= wrist_lever_m < inf");
  }
  if (!(finger_lever_m >= 0.0) || !std::isfinite(finger_lever_m)) {
    return ViolatedConstraint("FieldFusionOptions::finger_lever_m", finger_lever_m,
                              "0 <= finger_lever_m < inf");
  }
  return Status::Ok();
}

double SurfaceNoise(const JitterEstimate& jitter, const FieldFusionOptions& options) {
  return SurfaceNoise(jitter, options.wrist_lever_m, options.finger_lever_m);
}

double NetworkShare(double surface_noise_m, const FieldFusionOptions& options) {
  if (!options.enabled) return 1.0;
  const double s2 = surface_noise_m * surface_noise_m;
  return s2 / (s2 + options.network_sigma_m * options.network_sigma_m);
}

DenoisedField FuseFields(const DenoisedField& observed, const DenoisedField& network, double w) {
  assert(observed.size() == network.size());
  assert(w >= 0.0 && w <= 1.0);
  DenoisedField fused = observed;
  const float share = static_cast<float>(w);
  for (int i = 0; i < fused.size(); ++i) {
    const float co = (1.0f - share) * observed.c_prob(i), cn = share * network.c_prob(i);
    fused.c_prob(i) = co + cn;
    if (cn <= 0.0f) continue;  // The observed correspondence, or none.
    if (co <= 0.0f) {
      fused.d(i) = network.d(i);
      fused.y.row(i) = network.y.row(i);
      continue;
    }
    fused.d(i) = (1.0f - share) * observed.d(i) + share * network.d(i);
    fused.y.row(i) = (1.0f - share) * observed.y.row(i) + share * network.y.row(i);
  }
  return fused;
}

}  // namespace toch::filter
