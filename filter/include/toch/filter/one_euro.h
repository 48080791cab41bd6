#pragma once

/// The One Euro filter (Casiez, Roussel, Vogel, CHI 2012) on the hand's parameters: the baseline a
/// streaming user would pick. It adds microseconds and knows nothing of contact.
///
/// A low-pass `x̂_t = α·x_t + (1 − α)·x̂_{t−1}` whose cut-off rises with the speed:
///
///   f_c = min_cutoff + beta·|dx̂|,   α(f, Δt) = 1 / (1 + τ/Δt),   τ = 1 / (2π f),
///
/// where `dx̂` is the speed, low-passed at `derivative_cutoff`; the finger joints may have their
/// own `min_cutoff` (`articulation_min_cutoff_hz`). Translation and shape are filtered
/// per coordinate. Each joint's rotation is filtered on SO(3) rather than on its axis-angle
/// coordinates, which wrap at π: the speed is the angle of `R̂_{t−1}ᵀ·R_t` over `Δt`, and the
/// update is `R̂_t = R̂_{t−1}·exp(α·log(R̂_{t−1}ᵀ·R_t))`.
///
/// **Noise-adaptive cut-offs** (`adaptation`). A tracker's jitter differs from tracker to tracker
/// and from wrist to fingers, and a cut-off right for one noise lags a cleaner stream for
/// nothing. With `adaptation`, every frame the stream's own jitter is estimated
/// (jitter_estimator.h) and each cut-off at rest is scaled by how it compares with a reference:
///
///   f_wrist  = min_cutoff · min((σ_trans,ref / σ̂_trans)^⅔, (σ_orient,ref / σ̂_orient)^⅔)
///   f_finger = articulation_min_cutoff · (σ_artic,ref / σ̂_artic)^⅔
///
/// each kept within `[lowest_cutoff_hz, highest_cutoff_hz]`; the wrist's also filters the shape.
/// The exponent ⅔ minimises the error of a first-order low-pass on a constant velocity `v` plus
/// white noise σ: the lag `v·Δt/α` against the noise `σ²·α/2` is least at `α ∝ (v/σ)^⅔`. Until the
/// estimate has `5` frames, the cut-offs are the ones configured.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <optional>

#include "toch/core/hand_params.h"
#include "toch/core/status.h"
#include "toch/filter/jitter_estimator.h"

namespace toch::filter {

struct OneEuroOptions {
  /// Cut-off at rest, Hz: lower smooths more and lags more.
  double min_cutoff_hz = 1.0;
  /// Speed coefficient, per unit of speed (s/m for translation, s/rad for rotation): higher lags
  /// less on fast motion.
  double beta = 0.0;
  /// Cut-off of the speed estimate, Hz.
  double derivative_cutoff_hz = 1.0;
  /// Cut-off at rest of the finger joints (`pose[3:48]`), Hz; 0: `min_cutoff_hz`. A tracker's
  /// noise on the fingers and on the wrist differ (the R sets have noisy fingers on an exact
  /// wrist, the T sets the reverse), so one cut-off for both smooths one of them too much.
  double articulation_min_cutoff_hz = 0.0;

  /// The noise at which the cut-offs at rest above hold, when they adapt to the stream's jitter
  /// (see above). Standard deviations per frame and per coordinate.
  struct NoiseAdaptation {
    double trans_m = 0.005;
    double global_orient_rad = 0.02;
    double articulation_rad = 0.05;
    /// Bounds of an adapted cut-off, Hz.
    double lowest_cutoff_hz = 0.1;
    double highest_cutoff_hz = 16.0;
    /// Frames the jitter is estimated over.
    int window_frames = 30;
  };
  /// Absent: the cut-offs are fixed.
  std::optional<NoiseAdaptation> adaptation;

  /// The cut-offs are positive (`articulation_min_cutoff_hz` may be 0) and `beta` is
  /// non-negative, all finite; an adaptation's noises and bounds are positive and finite, its
  /// lowest cut-off at most its highest, its window at least 3 frames.
  Status Validate() const;
};

class HandOneEuroFilter {
 public:
  /// Throws `std::invalid_argument` for invalid options.
  explicit HandOneEuroFilter(const OneEuroOptions& options = {});

  /// Filters the frame at `t_ns`. The first frame after construction or `Reset`, a frame whose
  /// time does not advance, or a change of side passes through and restarts the filter.
  /// `cutoff_scale` multiplies every cut-off at rest (`min_cutoff_hz`,
  /// `articulation_min_cutoff_hz`) for this step only: below 1 it smooths more (the refiner's hand
  /// in contact, refiner.h), after the adaptation. Precondition: `cutoff_scale > 0`.
  HandParams Filter(const HandParams& params, std::int64_t t_ns, double cutoff_scale = 1.0);

  void Reset();

  /// The cut-offs at rest of the last frame, Hz, before `cutoff_scale`: the wrist's and the
  /// fingers' (the configured ones, or the adapted ones with `adaptation`).
  double wrist_cutoff_hz() const { return wrist_cutoff_hz_; }
  double articulation_cutoff_hz() const { return articulation_cutoff_hz_; }

 private:
  struct Scalar {
    double value = 0.0;
    double speed = 0.0;
  };
  struct Rotation {
    Eigen::Matrix3d value = Eigen::Matrix3d::Identity();
    double speed = 0.0;
  };

  double Step(Scalar& state, double x, double dt, double min_cutoff_hz) const;
  void Step(Rotation& state, const Eigen::Vector3d& axis_angle, double dt,
            double min_cutoff_hz) const;

  /// Sets the cut-offs of the next step from the options and, with `adaptation`, the jitter.
  void UpdateCutoffs();

  OneEuroOptions options_;
  JitterEstimator jitter_;
  double wrist_cutoff_hz_ = 0.0;
  double articulation_cutoff_hz_ = 0.0;
  std::optional<std::int64_t> last_t_ns_;
  Side side_ = Side::kRight;
  std::array<Rotation, kNumJoints> rotations_{};
  std::array<Scalar, kNumBetas> betas_{};
  std::array<Scalar, 3> trans_{};
};

}  // namespace toch::filter
