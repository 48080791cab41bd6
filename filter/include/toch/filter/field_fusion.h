#pragma once

/// The field the fit follows: the observed field and the denoiser's, blended by how far each can
/// be trusted on this stream.
///
/// The denoiser projects a frame's field onto the interactions it learned. On a noisy stream that
/// is a correction; on a nearly clean one it is a pull toward the learned (synthetic) grasps,
/// away from a hand that was already right. So the fit's correspondences are an inverse-variance
/// blend of the observed field `o` (that of the smoothed tracked hand) and the denoised one `n`.
/// The network's share is
///
///   w = σ_s² / (σ_s² + σ_n²),
///
/// where σ_s is the stream's noise as a displacement of the hand's surface, from the jitter of
/// its parameters (jitter_estimator.h),
///
///   σ_s² = σ_trans² + (l_wrist · σ_orient)² + (l_finger · σ_artic)²
///
/// (a wrist rotation moves the hand's surface by about its lever `l_wrist`, a finger joint's the
/// finger beyond it by about `l_finger`; a lever may be set lower where the denoiser corrects
/// that noise less), and σ_n is the network's own error on a
/// correspondence, a constant chosen on val. Per object point, the correspondence probability
/// is blended, and where both fields have a correspondence (`c > 0`) so are its distance and its
/// point on the hand:
///
///   c = (1 − w)·c_o + w·c_n,   d = (1 − w)·d_o + w·d_n,   y = (1 − w)·y_o + w·y_n;
///
/// a correspondence that only one field has keeps that field's `d` and `y`, its probability
/// scaled by the field's share.
///
/// `w = 0` is the observed field (the fit without the prior, `toch eval`'s `fit_only`), `w = 1`
/// the denoised one; in between, the fit falls back smoothly toward the tracked hand as the
/// stream gets cleaner. Units: metres, radians.

#include <optional>

#include "toch/core/status.h"
#include "toch/filter/denoiser.h"
#include "toch/filter/jitter_estimator.h"

namespace toch::filter {

struct FieldFusionOptions {
  /// false: the fit follows the denoised field alone (`w = 1`), as the paper's method does.
  bool enabled = true;
  /// σ_n, the denoiser's error on a correspondence, metres. Chosen on val (configs/live.yaml).
  double network_sigma_m = 0.004;
  /// `l_wrist`: how far the wrist's rotation noise reaches across the hand, metres.
  double wrist_lever_m = 0.1;
  /// `l_finger`: how far a finger joint's rotation noise reaches along the finger, metres, as
  /// far as the denoiser corrects it. 0, chosen on val: the shipped denoiser corrects a noisy
  /// wrist but not noisy fingers, so finger jitter gives it no share (configs/live.yaml).
  double finger_lever_m = 0.0;

  /// `network_sigma_m > 0`, the levers >= 0, all finite.
  Status Validate() const;
};

/// σ_s with the fusion's levers: `SurfaceNoise(jitter, options.wrist_lever_m,
/// options.finger_lever_m)` (jitter_estimator.h).
double SurfaceNoise(const JitterEstimate& jitter, const FieldFusionOptions& options);

/// The network's share `w` in [0, 1] for a stream of surface noise `surface_noise_m` (σ_s);
/// 1 when fusion is disabled. Precondition: `options.Validate()` holds.
double NetworkShare(double surface_noise_m, const FieldFusionOptions& options);

/// The blend above of `observed` and `network`, with the network's share `w`. Where the blend has
/// no correspondence (`c = 0`), `d` and `y` are the observed field's; `queried` is the observed
/// field's. Preconditions: both fields have the same size, `0 <= w <= 1`.
DenoisedField FuseFields(const DenoisedField& observed, const DenoisedField& network, double w);

}  // namespace toch::filter
