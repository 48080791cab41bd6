#pragma once

/// What a tracker observed of a hand when it gives no MANO parameters: its 21 keypoints, or the
/// vertices of the hand model itself, in the tracker's world frame. A per-stream stage
/// (filter/hand_observation_fitter.h) turns it into the hand's parameters.

#include <array>

#include "toch/core/keypoint_order.h"
#include "toch/core/types.h"

namespace toch {

/// A keypoint observation needs at least this many keypoints with a confidence above 0, and this
/// many of them on the palm (`kPalmKeypoints`), to place a hand.
inline constexpr int kMinObservedKeypoints = 4;
inline constexpr int kMinObservedPalmKeypoints = 3;
/// The palm's keypoints in MANO's order: the wrist and the first joint of index, middle, pinky,
/// ring and thumb, which move rigidly with the hand's global orientation.
inline constexpr std::array<int, 6> kPalmKeypoints = {0, 1, 4, 7, 10, 13};

struct HandObservation {
  enum class Kind { kKeypoints, kVertices };
  Kind kind = Kind::kKeypoints;
  /// `kKeypoints`: the 21 keypoints in MANO's order (keypoint_order.h), metres, world frame.
  Keypoints keypoints = Keypoints::Zero();
  /// `kKeypoints`: each keypoint's confidence in [0, 1], MANO's order; 0 leaves it out.
  KeypointValues confidence = [] {
    KeypointValues ones;
    ones.fill(1.0);
    return ones;
  }();
  /// The order the tracker listed its keypoints in, which its answer uses too.
  KeypointOrder order = KeypointOrder::kMano;
  /// `kVertices`: `V x 3` positions in the hand model's own topology (V its vertex count),
  /// metres, world frame.
  Points3f vertices;
  /// Whether the frame gave the hand's shape (`HandParams::betas`), which is then held; else it
  /// is estimated over the stream's first frames.
  bool shape_given = false;
};

}  // namespace toch
