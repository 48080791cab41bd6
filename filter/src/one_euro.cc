#include "toch/filter/one_euro.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>

#include "toch/core/so3.h"

namespace toch::filter {
namespace {

using so3::Exp;
using so3::Log;

constexpr double kPi = 3.14159265358979323846;

double Alpha(double cutoff_hz, double dt) {
  const double tau = 1.0 / (2.0 * kPi * cutoff_hz);
  return 1.0 / (1.0 + tau / dt);
}

Status Check(const char* name, double value, bool positive) {
  if (std::isfinite(value) && (positive ? value > 0.0 : value >= 0.0)) return Status::Ok();
  return ViolatedConstraint(std::string("OneEuroOptions::") + name, value,
                            std::string(name) + (positive ? " > 0" : " >= 0") + " and finite");
}

}  // namespace

Status OneEuroOptions::Validate() const {
  if (Status s = Check("min_cutoff_hz", min_cutoff_hz, true); !s.ok()) return s;
  if (Status s = Check("beta", beta, false); !s.ok()) return s;
  if (Status s = Check("articulation_min_cutoff_hz", articulation_min_cutoff_hz, false); !s.ok()) {
    return s;
  }
  if (Status s = Check("derivative_cutoff_hz", derivative_cutoff_hz, true); !s.ok()) return s;
  if (!adaptation) return Status::Ok();
  const NoiseAdaptation& a = *adaptation;
  if (Status s = Check("adaptation.trans_m", a.trans_m, true); !s.ok()) return s;
  if (Status s = Check("adaptation.global_orient_rad", a.global_orient_rad, true); !s.ok()) {
    return s;
  }
  if (Status s = Check("adaptation.articulation_rad", a.articulation_rad, true); !s.ok()) {
    return s;
  }
  if (Status s = Check("adaptation.lowest_cutoff_hz", a.lowest_cutoff_hz, true); !s.ok()) {
    return s;
  }
  if (Status s = Check("adaptation.highest_cutoff_hz", a.highest_cutoff_hz, true); !s.ok()) {
    return s;
  }
  if (a.lowest_cutoff_hz > a.highest_cutoff_hz) {
    std::ostringstream rule;
    rule << "lowest_cutoff_hz <= highest_cutoff_hz (" << a.highest_cutoff_hz << ")";
    return ViolatedConstraint("OneEuroOptions::adaptation.lowest_cutoff_hz", a.lowest_cutoff_hz,
                              rule.str());
  }
  if (a.window_frames < 3) {
    return ViolatedConstraint("OneEuroOptions::adaptation.window_frames", a.window_frames,
                              "window_frames >= 3");
  }
  return Status::Ok();
}

HandOneEuroFilter::HandOneEuroFilter(const OneEuroOptions& options)
    : options_(options),
      jitter_(options.adaptation ? std::max(3, options.adaptation->window_frames) : 3) {
  if (Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  UpdateCutoffs();
}

void HandOneEuroFilter::Reset() {
  last_t_ns_.reset();
  jitter_.Reset();
  UpdateCutoffs();
}

void HandOneEuroFilter::UpdateCutoffs() {
  wrist_cutoff_hz_ = options_.min_cutoff_hz;
  articulation_cutoff_hz_ = options_.articulation_min_cutoff_hz > 0.0
                                ? options_.articulation_min_cutoff_hz
                                : options_.min_cutoff_hz;
  if (!options_.adaptation) return;
  const std::optional<JitterEstimate> jitter = jitter_.Estimate();
  if (!jitter) return;
  const OneEuroOptions::NoiseAdaptation& a = *options_.adaptation;
  // (reference / estimate)^(2/3), infinite for a noiseless coordinate: clamped below.
  const auto factor = [](double reference, double estimate) {
    return estimate > 0.0 ? std::cbrt((reference / estimate) * (reference / estimate))
                          : std::numeric_limits<double>::infinity();
  };
  const auto clamp = [&a](double hz) {
    return std::clamp(hz, a.lowest_cutoff_hz, a.highest_cutoff_hz);
  };
  wrist_cutoff_hz_ =
      clamp(wrist_cutoff_hz_ * std::min(factor(a.trans_m, jitter->trans_m),
                                        factor(a.global_orient_rad, jitter->global_orient_rad)));
  articulation_cutoff_hz_ =
      clamp(articulation_cutoff_hz_ * factor(a.articulation_rad, jitter->articulation_rad));
}

double HandOneEuroFilter::Step(Scalar& state, double x, double dt, double min_cutoff_hz) const {
  const double speed = (x - state.value) / dt;
  state.speed += Alpha(options_.derivative_cutoff_hz, dt) * (speed - state.speed);
  const double cutoff = min_cutoff_hz + options_.beta * std::abs(state.speed);
  state.value += Alpha(cutoff, dt) * (x - state.value);
  return state.value;
}

void HandOneEuroFilter::Step(Rotation& state, const Eigen::Vector3d& axis_angle, double dt,
                             double min_cutoff_hz) const {
  const Eigen::Vector3d delta = Log(state.value.transpose() * Exp(axis_angle));
  const double speed = delta.norm() / dt;
  state.speed += Alpha(options_.derivative_cutoff_hz, dt) * (speed - state.speed);
  const double cutoff = min_cutoff_hz + options_.beta * state.speed;
  state.value = state.value * Exp(Alpha(cutoff, dt) * delta);
}

HandParams HandOneEuroFilter::Filter(const HandParams& params, std::int64_t t_ns,
                                     double cutoff_scale) {
  assert(cutoff_scale > 0.0);
  const bool restart = !last_t_ns_ || t_ns <= *last_t_ns_ || params.side != side_;
  const double dt = restart ? 0.0 : 1e-9 * static_cast<double>(t_ns - *last_t_ns_);
  last_t_ns_ = t_ns;
  side_ = params.side;
  if (restart) jitter_.Reset();
  if (options_.adaptation) {
    jitter_.Add(params);
    UpdateCutoffs();
  }
  if (restart) {
    for (int k = 0; k < kNumJoints; ++k) {
      rotations_[k] = {
          Exp(Eigen::Vector3d(params.pose[3 * k], params.pose[3 * k + 1], params.pose[3 * k + 2])),
          0.0};
    }
    for (int i = 0; i < kNumBetas; ++i) betas_[i] = {params.betas[i], 0.0};
    for (int i = 0; i < 3; ++i) trans_[i] = {params.trans[i], 0.0};
    return params;
  }
  HandParams out = params;
  const double min_cutoff_hz = cutoff_scale * wrist_cutoff_hz_;
  const double articulation_cutoff_hz = cutoff_scale * articulation_cutoff_hz_;
  for (int k = 0; k < kNumJoints; ++k) {
    Step(rotations_[k],
         Eigen::Vector3d(params.pose[3 * k], params.pose[3 * k + 1], params.pose[3 * k + 2]), dt,
         k == 0 ? min_cutoff_hz : articulation_cutoff_hz);
    const Eigen::Vector3d w = Log(rotations_[k].value);
    for (int a = 0; a < 3; ++a) out.pose[3 * k + a] = w[a];
  }
  for (int i = 0; i < kNumBetas; ++i) {
    out.betas[i] = Step(betas_[i], params.betas[i], dt, min_cutoff_hz);
  }
  for (int i = 0; i < 3; ++i) out.trans[i] = Step(trans_[i], params.trans[i], dt, min_cutoff_hz);
  return out;
}

}  // namespace toch::filter
