#pragma once

/// Synthetic tracking noise on the hand parameters of clean frames.
///
/// The authors' sets (Zhou et al., ECCV 2022, Section 4.3) add i.i.d. Gaussian noise
/// per frame to the hand's parameters in the world frame, the object's pose left exact:
///   T0.01, T0.02: sigma 0.01 m, 0.02 m on `trans`;
///   R-low, R-high: sigma on the articulation `pose[3:48]` (axis-angle, radians). The paper's
///     sigma 0.3 / 0.5 act on MANO's 24 PCA coefficients, which this hand does not have, so the
///     articulation sigma is calibrated (`CalibrateArticulationSigma`) to reproduce the paper's raw
///     MPJPE of those sets, 4.58 mm and 7.53 mm (docs/DATA.md);
///   B: T0.01 + R-low + sigma 0.05 rad on the global orientation `pose[0:3]`.
/// The `tracker` set models a real tracker instead: Ornstein–Uhlenbeck drift on `trans` and
/// `pose` (temporally correlated), bursts of strong i.i.d. jitter, and dropouts during which the
/// tracker repeats its last output (hand and object frozen, `seq` and `t_ns` advancing).

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "toch/core/hand_model.h"
#include "toch/core/status.h"
#include "toch/transports/messages.h"

namespace toch::replay {

/// The paper's raw MPJPE of its R sets (Table 1), millimetres: the calibration targets.
inline constexpr double kRLowTargetMpjpeMm = 4.58;
inline constexpr double kRHighTargetMpjpeMm = 7.53;
/// The articulation sigmas calibrated on this project's default hand and synthetic grasps
/// (docs/DATA.md), radians per axis-angle component.
inline constexpr double kRLowArticulationSigmaRad = 0.083;
inline constexpr double kRHighArticulationSigmaRad = 0.137;

struct NoiseSet {
  /// The set's name, as in file paths and recording headers ("T0.01", "tracker").
  std::string name;

  /// i.i.d. Gaussian sigma per frame on `trans` (metres), on the articulation `pose[3:48]` and on
  /// the global orientation `pose[0:3]` (radians). Each >= 0.
  double trans_sigma_m = 0.0;
  double articulation_sigma_rad = 0.0;
  double global_orient_sigma_rad = 0.0;

  /// Ornstein–Uhlenbeck drift: stationary sigma on `trans` (metres), on the articulation and the
  /// global orientation (radians), with correlation time `drift_time_constant_s`. Zero disables.
  double drift_trans_sigma_m = 0.0;
  double drift_articulation_sigma_rad = 0.0;
  double drift_global_orient_sigma_rad = 0.0;
  double drift_time_constant_s = 0.5;

  /// Bursts of jitter start with this rate (per second), last `burst_duration_s`, and add i.i.d.
  /// noise of `burst_trans_sigma_m` on `trans` and `burst_articulation_sigma_rad` on the
  /// articulation. A zero rate disables them.
  double burst_rate_hz = 0.0;
  double burst_duration_s = 0.3;
  double burst_trans_sigma_m = 0.0;
  double burst_articulation_sigma_rad = 0.0;

  /// Dropouts start with this rate (per second) and last `min..max_dropout_frames` frames, during
  /// which the previous output is repeated. A zero rate disables them.
  double dropout_rate_hz = 0.0;
  int min_dropout_frames = 2;
  int max_dropout_frames = 8;

  /// Ok, or the first rule broken: `NoiseSet::x = v. Violated constraint: ...`.
  Status Validate() const;
};

/// The six standard sets: T0.01, T0.02, R-low, R-high, B and tracker, with the articulation sigmas
/// given (by default the calibrated constants above).
std::vector<NoiseSet> StandardNoiseSets(double r_low_sigma_rad = kRLowArticulationSigmaRad,
                                        double r_high_sigma_rad = kRHighArticulationSigmaRad);

/// The standard set named `name` (one of `StandardNoiseSets`' names), with the calibrated sigmas.
/// Throws `std::invalid_argument` for another name.
NoiseSet StandardNoiseSet(std::string_view name);

/// `clean` with `set`'s noise added, deterministic for `seed`; `fps` converts the rates and times
/// to frames. `stream`, `seq` and `t_ns` are kept. Throws `std::invalid_argument` for an invalid
/// set or `fps`.
std::vector<transports::FrameMsg> ApplyNoise(const NoiseSet& set,
                                             const std::vector<transports::FrameMsg>& clean,
                                             double fps, std::uint64_t seed);

/// The mean 21-keypoint MPJPE (millimetres) of `noisy` against `clean` hands, posed with `model`.
/// Precondition: the same number of frames, at least one.
double MeanKeypointMpjpeMm(const HandModel& model, const std::vector<transports::FrameMsg>& clean,
                           const std::vector<transports::FrameMsg>& noisy);

/// The articulation sigma whose i.i.d. noise gives a mean MPJPE of `target_mpjpe_mm` over the
/// hands `clean` (secant iterations on the measured MPJPE, each over every hand with the same
/// seeded draws). Precondition: `clean` is not empty, the target positive.
double CalibrateArticulationSigma(const HandModel& model, const std::vector<HandParams>& clean,
                                  double target_mpjpe_mm, std::uint64_t seed);

}  // namespace toch::replay
