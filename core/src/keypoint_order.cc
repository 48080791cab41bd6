#include "toch/core/keypoint_order.h"

namespace toch {

std::string_view KeypointOrderName(KeypointOrder order) {
  switch (order) {
    case KeypointOrder::kMano:
      return "mano";
    case KeypointOrder::kMediapipe:
      return "mediapipe";
  }
  return "unknown";
}

std::optional<KeypointOrder> ParseKeypointOrder(std::string_view name) {
  if (name == "mano") return KeypointOrder::kMano;
  if (name == "mediapipe") return KeypointOrder::kMediapipe;
  return std::nullopt;
}

Keypoints ToManoOrder(const Keypoints& given, KeypointOrder order) {
  if (order == KeypointOrder::kMano) return given;
  Keypoints mano;
  for (int i = 0; i < kNumKeypoints; ++i) mano.row(kManoOfMediapipe[i]) = given.row(i);
  return mano;
}

KeypointValues ToManoOrder(const KeypointValues& given, KeypointOrder order) {
  if (order == KeypointOrder::kMano) return given;
  KeypointValues mano{};
  for (int i = 0; i < kNumKeypoints; ++i) mano[kManoOfMediapipe[i]] = given[i];
  return mano;
}

Keypoints FromManoOrder(const Keypoints& mano, KeypointOrder order) {
  if (order == KeypointOrder::kMano) return mano;
  Keypoints given;
  for (int i = 0; i < kNumKeypoints; ++i) given.row(i) = mano.row(kManoOfMediapipe[i]);
  return given;
}

}  // namespace toch
