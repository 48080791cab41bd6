#include "toch/filter/jitter_estimator.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <utility>
#include <vector>

#include "toch/core/so3.h"

namespace toch::filter {
namespace {

/// The median of |Δ²| of a normal variable of standard deviation √6·σ is 0.6745·√6·σ.
constexpr double kMedianToSigma = 1.0 / (0.6744897501960817 * 2.449489742783178);

Eigen::Matrix3d JointRotation(const HandParams& hand, int joint) {
  return so3::Exp(
      Eigen::Vector3d(hand.pose[3 * joint], hand.pose[3 * joint + 1], hand.pose[3 * joint + 2]));
}

/// σ̂ of the coordinates `[begin, end)` of every frame in `window`.
template <typename Window>
double Sigma(const Window& window, int begin, int end) {
  std::vector<double> values;
  values.reserve(window.size() * static_cast<std::size_t>(end - begin));
  for (const auto& d : window) {
    for (int i = begin; i < end; ++i) values.push_back(d[i]);
  }
  return SigmaFromSecondDifferences(std::move(values));
}

}  // namespace

double SurfaceNoise(const JitterEstimate& jitter, double wrist_lever_m, double finger_lever_m) {
  const double orient = wrist_lever_m * jitter.global_orient_rad;
  const double artic = finger_lever_m * jitter.articulation_rad;
  return std::sqrt(jitter.trans_m * jitter.trans_m + orient * orient + artic * artic);
}

double SigmaFromSecondDifferences(std::vector<double> second_differences) {
  assert(!second_differences.empty());
  for (double& x : second_differences) x = std::abs(x);
  const auto mid =
      second_differences.begin() + static_cast<std::ptrdiff_t>(second_differences.size() / 2);
  std::nth_element(second_differences.begin(), mid, second_differences.end());
  return kMedianToSigma * *mid;
}

JitterEstimator::JitterEstimator(int window_frames) : window_frames_(window_frames) {
  assert(window_frames >= 3);
}

void JitterEstimator::Reset() {
  frames_ = 0;
  window_.clear();
}

void JitterEstimator::Add(const HandParams& hand) {
  Frame next;
  next.trans = Eigen::Vector3d(hand.trans[0], hand.trans[1], hand.trans[2]);
  for (int k = 0; k < kNumJoints; ++k) next.rotations[k] = JointRotation(hand, k);
  if (frames_ > 0) {
    next.trans_step = next.trans - last_.trans;
    for (int k = 0; k < kNumJoints; ++k) {
      next.increments[k] = so3::Log(last_.rotations[k].transpose() * next.rotations[k]);
    }
  }
  if (frames_ > 1) {
    Differences d;
    const Eigen::Vector3d trans = next.trans_step - last_.trans_step;
    for (int i = 0; i < 3; ++i) d[i] = trans[i];
    for (int k = 0; k < kNumJoints; ++k) {
      const Eigen::Vector3d w = next.increments[k] - last_.increments[k];
      for (int a = 0; a < 3; ++a) d[3 + 3 * k + a] = w[a];
    }
    window_.push_back(d);
    if (static_cast<int>(window_.size()) > window_frames_ - 2) window_.pop_front();
  }
  last_ = next;
  ++frames_;
}

std::optional<JitterEstimate> JitterEstimator::Estimate(int min_frames) const {
  if (frames_ < std::max(min_frames, 3)) return std::nullopt;
  JitterEstimate e;
  e.trans_m = Sigma(window_, 0, 3);
  e.global_orient_rad = Sigma(window_, 3, 6);
  e.articulation_rad = Sigma(window_, 6, kCoords);
  return e;
}

}  // namespace toch::filter
