#pragma once

/// The hand's parameters, in MANO's convention.

#include <array>
#include <optional>
#include <string_view>

namespace toch {

enum class Side { kRight, kLeft };

/// "right" or "left".
std::string_view SideName(Side side);
/// Parses "right" / "left"; anything else is `std::nullopt`.
std::optional<Side> ParseSide(std::string_view name);

inline constexpr int kNumJoints = 16;
inline constexpr int kNumPose = 3 * kNumJoints;
inline constexpr int kNumBetas = 10;
inline constexpr int kNumKeypoints = 21;

struct HandParams {
  /// Axis-angle rotations (radians) of MANO's 16 joints in MANO's order: the global orientation
  /// about the wrist, then index 1–3, middle 1–3, pinky 1–3, ring 1–3, thumb 1–3.
  std::array<double, kNumPose> pose{};
  /// Shape coefficients (unitless, about one standard deviation per unit).
  std::array<double, kNumBetas> betas{};
  /// Translation added after skinning, metres.
  std::array<double, 3> trans{};
  Side side = Side::kRight;
};

/// The same hand seen in a mirror `x -> -x`: each joint's axis-angle `(x, y, z)` becomes
/// `(x, -y, -z)`, `trans_x` is negated and the side flips. `Mirrored(Mirrored(p)) == p` exactly.
HandParams Mirrored(const HandParams& params);

}  // namespace toch
