#include "toch/core/hand_params.h"

namespace toch {

std::string_view SideName(Side side) { return side == Side::kLeft ? "left" : "right"; }

std::optional<Side> ParseSide(std::string_view name) {
  if (name == "right") return Side::kRight;
  if (name == "left") return Side::kLeft;
  return std::nullopt;
}

HandParams Mirrored(const HandParams& params) {
  HandParams mirrored = params;
  // Reflecting x -> -x maps a rotation R to M R M with M = diag(-1, 1, 1), which turns the
  // axis-angle vector (x, y, z) into (x, -y, -z). Negation is exact, so mirroring twice restores
  // every bit.
  for (int joint = 0; joint < kNumJoints; ++joint) {
    mirrored.pose[3 * joint + 1] = -params.pose[3 * joint + 1];
    mirrored.pose[3 * joint + 2] = -params.pose[3 * joint + 2];
  }
  mirrored.trans[0] = -params.trans[0];
  mirrored.side = params.side == Side::kRight ? Side::kLeft : Side::kRight;
  return mirrored;
}

}  // namespace toch
