#pragma once

/// A running estimate of a tracker's jitter: the standard deviation of the frame-to-frame noise
/// on the hand's parameters, per group (the wrist's translation, the wrist's orientation, the
/// finger joints), from the stream alone.
///
/// Each frame gives the second difference of every coordinate, `x_t − 2·x_{t−1} + x_{t−2}`
/// (translation, metres), and of every joint's rotation, `ω_t − ω_{t−1}` with
/// `ω_t = log(R_{t−1}ᵀ·R_t)` (radians). For i.i.d. noise of standard deviation σ on top of a
/// motion smooth at the frame rate, a second difference has standard deviation `√6·σ`, so
///
///   σ̂ = median |Δ²| / (0.6745·√6)
///
/// over the last `window_frames` frames' second differences of the group's coordinates pooled.
/// The median ignores the few frames of fast motion (a closing grasp) that a standard deviation
/// would count as noise. Frames are assumed equally spaced in time; a repeated frame (a tracker
/// that holds its output) counts as no noise.

#include <Eigen/Core>
#include <array>
#include <deque>
#include <optional>
#include <vector>

#include "toch/core/hand_params.h"

namespace toch::filter {

/// Standard deviations of the noise per frame, per coordinate.
struct JitterEstimate {
  /// On `trans`, metres.
  double trans_m = 0.0;
  /// On the global orientation (`pose[0:3]`), radians.
  double global_orient_rad = 0.0;
  /// On the finger joints (`pose[3:48]`), radians.
  double articulation_rad = 0.0;
};

/// The stream's noise as a displacement of the hand's surface, metres:
///
///   σ_s = √(σ_trans² + (l_wrist · σ_orient)² + (l_finger · σ_artic)²),
///
/// a wrist rotation moving the hand's surface by about its lever `l_wrist`, a finger joint's the
/// finger beyond it by about `l_finger` (metres). Precondition: levers >= 0.
double SurfaceNoise(const JitterEstimate& jitter, double wrist_lever_m, double finger_lever_m);

/// σ̂ = median |Δ²| / (0.6745·√6) of the second differences `x_t − 2·x_{t−1} + x_{t−2}` of any
/// coordinates pooled (units as given). Precondition: not empty.
double SigmaFromSecondDifferences(std::vector<double> second_differences);

class JitterEstimator {
 public:
  /// Precondition: `window_frames >= 3`.
  explicit JitterEstimator(int window_frames = 30);

  /// The next frame of the stream (any one frame of reference, kept for the whole stream).
  void Add(const HandParams& hand);
  /// Forgets every frame (a new stream, or a reset of one).
  void Reset();

  /// The estimate over the window; `std::nullopt` until `min_frames` frames have been added
  /// since construction or `Reset` (at least 3: one second difference).
  std::optional<JitterEstimate> Estimate(int min_frames = 5) const;

 private:
  static constexpr int kCoords = 3 + 3 + 3 * (kNumJoints - 1);
  /// One frame's second differences: trans (3), global orientation (3), fingers (45).
  using Differences = std::array<double, kCoords>;
  /// A frame's translation and joint rotations, and the steps to them from the frame before
  /// (translation difference, rotation increment `ω`).
  struct Frame {
    Eigen::Vector3d trans;
    std::array<Eigen::Matrix3d, kNumJoints> rotations;
    Eigen::Vector3d trans_step;
    std::array<Eigen::Vector3d, kNumJoints> increments;
  };

  int window_frames_;
  /// Frames added since the last reset.
  int frames_ = 0;
  Frame last_;
  std::deque<Differences> window_;
};

}  // namespace toch::filter
