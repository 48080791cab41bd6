#pragma once

/// How far a correspondence's target may lie from the tracked hand before the fit drops it: a
/// gate set by the stream's own noise.
///
/// The fit follows correspondences `(y_j, t_j)`: a point `y_j` on the canonical hand and its
/// target `t_j = o_j + d_j·n_j` by the object's surface. Before the solve, those whose target lies
/// farther than `G` from `y_j` on the tracked (smoothed) hand are dropped
/// (`GateByObservation`, fitter.h). As a grasp is released, the denoiser's field holds the
/// contact for a few frames while the tracked hand leaves, and without a gate the fit follows it
/// back to the object. The gate must still pass the targets that correct the tracker's own
/// error, which grows with its noise. So
///
///   G = G₀ + k·σ_s,
///
/// `G₀` (`floor_m`) and `k` (`noise_multiple`), with σ_s the stream's surface noise as the bound
/// on the correction takes it (correction_bound.h: its levers, both the wrist's and the fingers').
/// A tracker with 1 cm of jitter gets a tighter gate than one with 2 cm. Before the stream's
/// noise is known (its first frames), the fitter's fixed `correspondence_gate_m` applies.
///
/// Units: metres.

#include "toch/core/status.h"

namespace toch::filter {

struct CorrespondenceGateOptions {
  /// false: the fitter's fixed `FitterOptions::correspondence_gate_m` on every frame.
  bool enabled = true;
  /// `G₀`, the gate of a stream without noise, metres. Chosen on val with `noise_multiple`
  /// (configs/live.yaml, docs/EVAL.md): against the fixed 2.5 cm, 1.5 cm + 0.5·σ_s lowered the
  /// refiner's MPJPE on every set with wrist noise (T0.01 7.90 -> 7.69 mm, B 9.85 -> 9.66 mm,
  /// tracker 14.27 -> 14.07 mm) with its C-IoU within 0.2 points or higher. A wider gate (1.5 cm
  /// + 0.75·σ_s) let T0.02's fit follow the field's memory again (12.60 -> 12.86 mm); a tighter
  /// floor (1 cm) cut good targets (T0.02's C-IoU 21.7 -> 21.5 %, B's 30.1 -> 29.8 %).
  double floor_m = 0.015;
  /// `k`, the gate's growth per metre of the stream's surface noise.
  double noise_multiple = 0.5;

  /// `floor_m > 0`, `noise_multiple >= 0`, both finite.
  Status Validate() const;
};

/// `G = G₀ + k·σ_s` for a stream of surface noise `surface_noise_m`. Precondition: the options
/// are valid and `surface_noise_m >= 0`.
double GateDistance(double surface_noise_m, const CorrespondenceGateOptions& options);

}  // namespace toch::filter
