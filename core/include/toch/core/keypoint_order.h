#pragma once

/// The orders in which trackers list a hand's 21 keypoints, and the one conversion between each
/// of them and the hand model's own order.
///
/// - **MANO's** (`kMano`, the order of `PosedHand::keypoints`): the 16 joints (0 the wrist; 1–3
///   index, 4–6 middle, 7–9 pinky, 10–12 ring, 13–15 thumb, each from the base outwards), then
///   the tips of thumb, index, middle, ring and pinky (16–20). toch works in this order.
/// - **MediaPipe's** (`kMediapipe`, HandLandmarker's 21 landmarks): 0 the wrist; 1–4 thumb CMC,
///   MCP, IP, tip; 5–8 index MCP, PIP, DIP, tip; 9–12 middle; 13–16 ring; 17–20 pinky.
///
/// Landmark `i` of MediaPipe is MANO keypoint `kManoOfMediapipe[i]`: the wrist, each finger's
/// three joints base outwards and its tip correspond one to one. The correspondence is by name;
/// the points themselves differ a little, since MANO's joints are regressed from its surface and
/// MediaPipe's are anatomical estimates. The largest difference is the thumb's base: MediaPipe's
/// landmark 1 is the carpometacarpal joint, at the wrist end of the thumb's metacarpal; MANO's
/// thumb joint 1 is regressed from the thenar eminence's surface and sits further from the wrist,
/// by an offset that depends on the hand model (docs/PROTOCOL.md).

#include <Eigen/Core>
#include <array>
#include <optional>
#include <string_view>

#include "toch/core/hand_params.h"

namespace toch {

/// 21 keypoints, one per row, metres.
using Keypoints = Eigen::Matrix<double, kNumKeypoints, 3, Eigen::RowMajor>;
/// One value (a confidence, a weight) per keypoint.
using KeypointValues = std::array<double, kNumKeypoints>;

enum class KeypointOrder { kMano, kMediapipe };

/// "mano" or "mediapipe".
std::string_view KeypointOrderName(KeypointOrder order);
/// Parses the names above; anything else is `std::nullopt`.
std::optional<KeypointOrder> ParseKeypointOrder(std::string_view name);

/// The MANO keypoint of each MediaPipe landmark (see the file comment).
inline constexpr std::array<int, kNumKeypoints> kManoOfMediapipe = {
    0, 13, 14, 15, 16, 1, 2, 3, 17, 4, 5, 6, 18, 10, 11, 12, 19, 7, 8, 9, 20};

/// Keypoints listed in `order`, in MANO's order.
Keypoints ToManoOrder(const Keypoints& given, KeypointOrder order);
KeypointValues ToManoOrder(const KeypointValues& given, KeypointOrder order);
/// Keypoints in MANO's order, listed in `order`. The inverse of `ToManoOrder`.
Keypoints FromManoOrder(const Keypoints& mano, KeypointOrder order);

}  // namespace toch
