#pragma once

/// The grasp types that `toch synth` synthesises, after Feix et al.'s GRASP taxonomy (IEEE
/// Transactions on Human-Machine Systems, 2016), and the contacts each one requires.
///
/// | type | Feix | the hand | required contacts |
/// |---|---|---|---|
/// | `large_wrap` | large diameter | palm and fingers wrap a thick object, thumb abducted | palm, thumb, 3 finger segments |
/// | `medium_wrap` | medium wrap | palm and fingers wrap a thinner object, thumb adducted | palm, thumb, 3 finger segments |
/// | `power_sphere` | power sphere | palm and spread fingers round a ball-like part | palm, thumb, 3 finger segments |
/// | `precision_tripod` | tripod | the pads of thumb, index and middle | thumb, index and middle tips, opposed |
/// | `pinch` | palmar pinch | the pads of thumb and index | thumb and index tips, opposed |
/// | `lateral` | lateral | the thumb's pad against the index finger's side | thumb tip, index middle or proximal segment |
/// | `hook` | hook | the four fingers curl round a handle or rim, no thumb | 2 fingers, each with 2 segments |
/// | `palm_support` | (platform) | the object rests on the open palm | palm |
///
/// Every type but `palm_support` must also hold its object in force closure (force_closure.h).
/// Each type applies to a range of the object's thickness at the grasp point: the chord through
/// the object along the hand's approach direction.

#include <array>
#include <optional>
#include <string_view>

#include "toch/core/status.h"

namespace toch::replay {

enum class GraspType {
  kLargeWrap,
  kMediumWrap,
  kPowerSphere,
  kPrecisionTripod,
  kPinch,
  kLateral,
  kHook,
  kPalmSupport,
};
inline constexpr int kNumGraspTypes = 8;

/// Every type, in declaration order.
const std::array<GraspType, kNumGraspTypes>& AllGraspTypes();
/// The snake_case name (`large_wrap`, `medium_wrap`, `power_sphere`, `precision_tripod`,
/// `pinch`, `lateral`, `hook`, `palm_support`).
const char* GraspTypeName(GraspType type);
/// Parses a name above; anything else is `std::nullopt`.
std::optional<GraspType> ParseGraspType(std::string_view name);

/// Whether the type's palm must touch (wraps, power sphere, palm support).
bool RequiresPalm(GraspType type);
/// Whether the type must hold its object in force closure (all but palm support).
bool RequiresForceClosure(GraspType type);

/// How often a type is drawn and where it applies.
struct GraspTypeOptions {
  /// Relative frequency (>= 0); a type of weight 0 is never drawn.
  double weight = 1.0;
  /// The object's thickness at the grasp point, metres: [min, max].
  double min_thickness_m = 0.0;
  double max_thickness_m = 0.3;

  /// Ok, or `GraspTypeOptions::x = v. Violated constraint: ...` (prefixed by `name`).
  Status Validate(const char* name) const;
};

/// The default weights and thickness ranges, by type (`configs/synth.yaml` documents them).
std::array<GraspTypeOptions, kNumGraspTypes> DefaultGraspTypeOptions();

}  // namespace toch::replay
