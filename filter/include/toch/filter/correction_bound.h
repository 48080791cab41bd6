#pragma once

/// How far the refiner may move a tracked hand: a bound on its correction, set by the stream's
/// own noise.
///
/// The correction of a frame is the move from the tracked hand `H̃` (the tracker's own frame, in
/// the object's frame) to the refined hand `H`. Its size is their MPJPE over the 21 keypoints,
///
///   d = (1/21) Σ_k ‖p_k(H) − p_k(H̃)‖.
///
/// A tracker whose hand jitters by σ_s (its surface noise, per frame and coordinate; see
/// `SurfaceNoise` in field_fusion.h, here with the bound's own levers) can be about `1.6·σ_s`
/// off (the mean norm of a 3-D Gaussian error) from its noise alone; a hand that sinks into its
/// object or floats beside it needs a few millimetres more. A correction much larger than both
/// is not justified by the input: it is the learned prior's pull toward its training grasps, or
/// a fit gone astray. The bound allows
///
///   D = D₀ + k·σ_s
///
/// (`floor_m`, `noise_multiple`), and scales a larger correction back toward the tracked hand:
///
///   H' = Blend(H̃, H, D / d)   when d > D,
///
/// where `Blend(a, b, α)` moves each joint's rotation `α` of the way along the geodesic from
/// `a`'s to `b`'s (quaternion slerp), and the translation and the shape linearly. The keypoints
/// follow the blend about linearly, so the bounded correction is about `D`. The fall-back is
/// smooth: a correction just past the bound is scaled by just under one. The fitter's
/// `max_deviation_m` stays as the guard against a diverged fit; this bound is the finer one,
/// and it tightens with a cleaner stream.
///
/// Units: metres.

#include "toch/core/hand_params.h"
#include "toch/core/status.h"
#include "toch/filter/hand_cost.h"
#include "toch/filter/jitter_estimator.h"

namespace toch::filter {

struct CorrectionBoundOptions {
  /// false: no bound (the fitter's `max_deviation_m` guard alone).
  bool enabled = true;
  /// `D₀`, the correction allowed on a stream without noise, metres. Chosen on val
  /// (configs/live.yaml): tighter floors scaled back corrections that pulled sunk fingers out of
  /// the object, and raised the intersection volume of the noisiest set.
  double floor_m = 0.020;
  /// `k`, the correction allowed per metre of the stream's surface noise.
  double noise_multiple = 3.0;
  /// The levers of the stream's surface noise (field_fusion.h): how far the wrist's rotation
  /// noise and a finger joint's reach across the hand, metres. Both count here: a noisy finger
  /// justifies a larger correction even where the denoiser has no share.
  double wrist_lever_m = 0.1;
  double finger_lever_m = 0.05;

  /// Every value finite and >= 0, `floor_m > 0`.
  Status Validate() const;
};

/// The correction allowed, `D = D₀ + k·σ_s`, for a stream of surface noise `surface_noise_m`.
double AllowedCorrection(double surface_noise_m, const CorrectionBoundOptions& options);

/// `Blend(from, to, alpha)` above: each joint's rotation slerped, the translation and the shape
/// linear; `alpha = 0` is `from`, `1` is `to`. The side is `from`'s. Precondition:
/// `0 <= alpha <= 1`.
HandParams BlendHands(const HandParams& from, const HandParams& to, double alpha);

/// The bounded hand `H'` and its scale.
struct BoundedCorrection {
  HandParams hand;
  /// `D / d` when the correction was scaled back, else 1.
  double scale = 1.0;
  /// `d`, the correction's size before the bound, metres.
  double size_m = 0.0;
};

/// `refined` with its correction from `tracked` bounded by `allowed_m` (both right hands in the
/// object's frame; their keypoints from `skinning`, as the fitter's deviation takes them).
BoundedCorrection BoundCorrection(const SkinningModel& skinning, const HandParams& tracked,
                                  const HandParams& refined, double allowed_m);

}  // namespace toch::filter
