#pragma once

/// The stage that turns a stream's observed hands (a tracker's 21 keypoints or the hand model's
/// vertices, core/hand_observation.h) into the hand's parameters, before the refiner corrects
/// them. The conversion is stateful, so it lives per stream: each side has its own
/// `KeypointFitter` (keypoint_fitter.h), warm-started from that side's previous frame, its shape
/// held at the frame's `betas` when given and else estimated over the side's first frames.
///
/// **Reset.** `Reset` forgets both sides (no previous frame, the shape estimated again); the
/// refiner calls it whenever its stream resets in time (time going backwards, or a gap). A
/// stream whose frames stop giving a shape after giving one goes on with the shape last given.
///
/// Units and frames are the observation's: metres, the tracker's world frame, and the result's
/// `HandParams` are in the world frame too (MANO's `trans`, flat-space pose).

#include <array>
#include <memory>

#include "toch/core/hand_observation.h"
#include "toch/core/hand_set.h"
#include "toch/filter/keypoint_fitter.h"

namespace toch::filter {

class HandObservationFitter {
 public:
  /// Throws `std::invalid_argument` for invalid options.
  explicit HandObservationFitter(const HandSet& hands, const KeypointFitterOptions& options = {});
  ~HandObservationFitter();

  /// The parameters of the hand of `side` seen as `observation`; `betas` is its shape when
  /// `observation.shape_given`. Throws `std::invalid_argument` for an observation the wire's
  /// decoder would have refused (too few keypoints, a vertex count other than the model's).
  HandParams Fit(const HandObservation& observation, Side side,
                 const std::array<double, kNumBetas>& betas);
  /// Starts the stream again, for both sides.
  void Reset();

 private:
  HandSet hands_;
  KeypointFitterOptions options_;
  /// Right, left; each built on first use.
  std::array<std::unique_ptr<KeypointFitter>, 2> fitters_;
};

}  // namespace toch::filter
