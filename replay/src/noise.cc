#include "toch/replay/noise.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "random.h"
#include "toch/core/metrics.h"

namespace toch::replay {
namespace {

/// One Ornstein–Uhlenbeck process per component, stationary from its first sample.
class Drift {
 public:
  Drift(int size, double sigma, double frames_per_tau) : x_(static_cast<std::size_t>(size), 0.0) {
    sigma_ = sigma;
    decay_ = std::exp(-1.0 / frames_per_tau);
  }
  void Step(Rng& rng, bool first) {
    for (double& x : x_) {
      x = first ? sigma_ * rng.Normal()
                : decay_ * x + std::sqrt(1.0 - decay_ * decay_) * sigma_ * rng.Normal();
    }
  }
  double operator[](std::size_t i) const { return x_[i]; }

 private:
  std::vector<double> x_;
  double sigma_ = 0.0;
  double decay_ = 0.0;
};

constexpr int kArticulation = kNumPose - 3;

}  // namespace

Status NoiseSet::Validate() const {
  if (name.empty()) return Status::Error("NoiseSet::name = ''. Violated constraint: non-empty");
  const std::pair<const char*, double> non_negative[] = {
      {"trans_sigma_m", trans_sigma_m},
      {"articulation_sigma_rad", articulation_sigma_rad},
      {"global_orient_sigma_rad", global_orient_sigma_rad},
      {"drift_trans_sigma_m", drift_trans_sigma_m},
      {"drift_articulation_sigma_rad", drift_articulation_sigma_rad},
      {"drift_global_orient_sigma_rad", drift_global_orient_sigma_rad},
      {"burst_rate_hz", burst_rate_hz},
      {"burst_duration_s", burst_duration_s},
      {"burst_trans_sigma_m", burst_trans_sigma_m},
      {"burst_articulation_sigma_rad", burst_articulation_sigma_rad},
      {"dropout_rate_hz", dropout_rate_hz}};
  for (const auto& [field, value] : non_negative) {
    if (!(value >= 0.0 && std::isfinite(value))) {
      return ViolatedConstraint(std::string("NoiseSet::") + field, value, ">= 0 and finite");
    }
  }
  if (!(drift_time_constant_s > 0.0 && std::isfinite(drift_time_constant_s))) {
    return ViolatedConstraint("NoiseSet::drift_time_constant_s", drift_time_constant_s, "> 0");
  }
  if (min_dropout_frames < 1) {
    return ViolatedConstraint("NoiseSet::min_dropout_frames", min_dropout_frames, ">= 1");
  }
  if (max_dropout_frames < min_dropout_frames) {
    return ViolatedConstraint("NoiseSet::max_dropout_frames", max_dropout_frames,
                              ">= min_dropout_frames");
  }
  return Status::Ok();
}

std::vector<NoiseSet> StandardNoiseSets(double r_low_sigma_rad, double r_high_sigma_rad) {
  std::vector<NoiseSet> sets(6);
  sets[0].name = "T0.01";
  sets[0].trans_sigma_m = 0.01;
  sets[1].name = "T0.02";
  sets[1].trans_sigma_m = 0.02;
  sets[2].name = "R-low";
  sets[2].articulation_sigma_rad = r_low_sigma_rad;
  sets[3].name = "R-high";
  sets[3].articulation_sigma_rad = r_high_sigma_rad;
  sets[4].name = "B";
  sets[4].trans_sigma_m = 0.01;
  sets[4].articulation_sigma_rad = r_low_sigma_rad;
  sets[4].global_orient_sigma_rad = 0.05;
  NoiseSet& tracker = sets[5];
  tracker.name = "tracker";
  tracker.trans_sigma_m = 0.002;
  tracker.articulation_sigma_rad = 0.01;
  tracker.drift_trans_sigma_m = 0.008;
  tracker.drift_articulation_sigma_rad = 0.05;
  tracker.drift_global_orient_sigma_rad = 0.03;
  tracker.drift_time_constant_s = 0.5;
  tracker.burst_rate_hz = 0.3;
  tracker.burst_duration_s = 0.3;
  tracker.burst_trans_sigma_m = 0.01;
  tracker.burst_articulation_sigma_rad = 0.08;
  tracker.dropout_rate_hz = 0.4;
  tracker.min_dropout_frames = 2;
  tracker.max_dropout_frames = 8;
  return sets;
}

NoiseSet StandardNoiseSet(std::string_view name) {
  std::string names;
  for (NoiseSet& set : StandardNoiseSets()) {
    if (set.name == name) return set;
    names += (names.empty() ? "" : ", ") + set.name;
  }
  throw std::invalid_argument("no standard noise set is named '" + std::string(name) +
                              "'; the standard sets are " + names);
}

std::vector<transports::FrameMsg> ApplyNoise(const NoiseSet& set,
                                             const std::vector<transports::FrameMsg>& clean,
                                             double fps, std::uint64_t seed) {
  if (const Status s = set.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  if (!(fps > 0.0 && std::isfinite(fps))) throw std::invalid_argument("ApplyNoise: fps <= 0");
  Rng rng(seed);
  const double frames_per_tau = set.drift_time_constant_s * fps;
  Drift drift_trans(3, set.drift_trans_sigma_m, frames_per_tau);
  Drift drift_orient(3, set.drift_global_orient_sigma_rad, frames_per_tau);
  Drift drift_articulation(kArticulation, set.drift_articulation_sigma_rad, frames_per_tau);
  const bool drifts = set.drift_trans_sigma_m > 0.0 || set.drift_global_orient_sigma_rad > 0.0 ||
                      set.drift_articulation_sigma_rad > 0.0;
  const int burst_frames = std::max(1, static_cast<int>(std::lround(set.burst_duration_s * fps)));
  int burst_left = 0, dropout_left = 0;

  std::vector<transports::FrameMsg> noisy;
  noisy.reserve(clean.size());
  for (std::size_t i = 0; i < clean.size(); ++i) {
    if (drifts) {
      drift_trans.Step(rng, i == 0);
      drift_orient.Step(rng, i == 0);
      drift_articulation.Step(rng, i == 0);
    }
    if (i > 0 && dropout_left == 0 && set.dropout_rate_hz > 0.0 &&
        rng.Bernoulli(set.dropout_rate_hz / fps)) {
      dropout_left = set.min_dropout_frames +
                     rng.UniformInt(set.max_dropout_frames - set.min_dropout_frames + 1);
    }
    if (dropout_left > 0) {
      --dropout_left;
      transports::FrameMsg held = noisy.back();
      held.seq = clean[i].seq;
      held.t_ns = clean[i].t_ns;
      noisy.push_back(std::move(held));
      continue;
    }
    if (burst_left == 0 && set.burst_rate_hz > 0.0 && rng.Bernoulli(set.burst_rate_hz / fps)) {
      burst_left = burst_frames;
    }
    const bool burst = burst_left > 0;
    if (burst) --burst_left;

    transports::FrameMsg frame = clean[i];
    HandParams& h = frame.hand;
    for (int a = 0; a < 3; ++a) {
      h.trans[a] += set.trans_sigma_m * rng.Normal() + drift_trans[a];
      if (burst) h.trans[a] += set.burst_trans_sigma_m * rng.Normal();
      h.pose[a] += set.global_orient_sigma_rad * rng.Normal() + drift_orient[a];
    }
    for (int k = 0; k < kArticulation; ++k) {
      h.pose[3 + k] += set.articulation_sigma_rad * rng.Normal() + drift_articulation[k];
      if (burst) h.pose[3 + k] += set.burst_articulation_sigma_rad * rng.Normal();
    }
    noisy.push_back(std::move(frame));
  }
  return noisy;
}

double MeanKeypointMpjpeMm(const HandModel& model, const std::vector<transports::FrameMsg>& clean,
                           const std::vector<transports::FrameMsg>& noisy) {
  if (clean.empty() || clean.size() != noisy.size()) {
    throw std::invalid_argument("MeanKeypointMpjpeMm: empty or different lengths");
  }
  double sum = 0.0;
  for (std::size_t i = 0; i < clean.size(); ++i) {
    sum += MpjpeMm(model.Pose(noisy[i].hand).keypoints, model.Pose(clean[i].hand).keypoints);
  }
  return sum / static_cast<double>(clean.size());
}

double CalibrateArticulationSigma(const HandModel& model, const std::vector<HandParams>& clean,
                                  double target_mpjpe_mm, std::uint64_t seed) {
  if (clean.empty() || !(target_mpjpe_mm > 0.0)) {
    throw std::invalid_argument("CalibrateArticulationSigma: no hands or a non-positive target");
  }
  std::vector<PosedHand> reference;
  reference.reserve(clean.size());
  for (const HandParams& h : clean) reference.push_back(model.Pose(h));
  const auto measure = [&](double sigma) {
    Rng rng(seed);
    double sum = 0.0;
    for (std::size_t i = 0; i < clean.size(); ++i) {
      HandParams h = clean[i];
      for (int k = 3; k < kNumPose; ++k) h.pose[k] += sigma * rng.Normal();
      sum += MpjpeMm(model.Pose(h).keypoints, reference[i].keypoints);
    }
    return sum / static_cast<double>(clean.size());
  };
  // MPJPE grows about linearly with sigma: a proportional guess, then secant steps.
  double s0 = 0.05, m0 = measure(s0);
  double s1 = s0 * target_mpjpe_mm / m0, m1 = measure(s1);
  for (int iteration = 0; iteration < 6 && std::abs(m1 - target_mpjpe_mm) > 1e-4; ++iteration) {
    const double slope = (m1 - m0) / (s1 - s0);
    if (!(std::abs(slope) > 0.0)) break;
    const double s2 = s1 + (target_mpjpe_mm - m1) / slope;
    s0 = s1, m0 = m1;
    s1 = s2, m1 = measure(s2);
  }
  return s1;
}

}  // namespace toch::replay
