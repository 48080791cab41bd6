#pragma once

/// Clean synthetic hand-object interaction sequences.
///
/// A sequence runs through the phases of `Phase` (recording.h): the hand approaches the object
/// from 10–15 cm with the fingers open, the fingers close until they touch the surface, the
/// object moves in the world with the hand fixed in the object's frame, then the fingers open and
/// the hand retreats.
///
/// The grasp is synthesised against the object's ray scene, in the object's frame:
/// 1. a surface point and its outward normal `n` are drawn; the hand is turned so that its
///    approach direction (the palm normal for power and precision grasps, between the palm and the
///    thumb side for lateral grasps) points along `-n`, with a random roll about `n`;
/// 2. the open hand (a pre-shape per grasp type) is moved along `-n` until its first vertex
///    touches (one ray per vertex), then backed off by a clearance;
/// 3. the fingers close as GraspIt's autograsp does: every joint of a finger flexes until a
///    segment at or distal to it touches (signed distance <= `touch_distance_m`); a segment in
///    contact stops its joint and those proximal to it, the distal ones go on; a step that would
///    penetrate deeper than `step_penetration_m` is halved;
/// 4. the grasp is accepted when its penetration (metrics.h, `ComputePenetrationDepth`) is at
///    most `max_penetration_m` and its contacts suit the type: power grasps touch with at least
///    `min_power_segments` finger segments, precision and lateral grasps with the thumb and
///    another finger. Otherwise a new surface point is drawn.
///
/// A left hand grasps the object's mirror image `x -> -x` as a right hand does, and the result is
/// mirrored back (`Mirrored`): the left grasp of the object itself.
///
/// Everything is deterministic for a seed (`std::mt19937_64` with its own float conversions).

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "toch/core/hand_model.h"
#include "toch/core/raycast.h"
#include "toch/core/status.h"
#include "toch/replay/objects.h"
#include "toch/replay/recording.h"
#include "toch/transports/messages.h"

namespace toch::replay {

enum class GraspType {
  /// The palm and the fingers wrap the object.
  kPower,
  /// Fingertips only: the thumb against the index (pinch) or index and middle (tripod).
  kPrecision,
  /// The thumb presses the object against the curled index finger's side.
  kLateral,
};
inline constexpr int kNumGraspTypes = 3;

/// "power", "precision" or "lateral".
const char* GraspTypeName(GraspType type);

/// An object prepared for synthesis: its mesh and ray scenes of it and of its mirror image.
class GraspTarget {
 public:
  /// Builds both scenes. Precondition: the mesh is closed and outward-oriented.
  GraspTarget(const RayDevice& device, SynthObject object);

  const SynthObject& object() const { return object_; }
  /// The scene a right hand grasps for `side`: the object for a right hand, its mirror image
  /// (`x -> -x`, winding reversed) for a left hand.
  const RayScene& scene(Side side) const { return side == Side::kRight ? right_ : mirrored_; }

 private:
  SynthObject object_;
  RayScene right_;
  RayScene mirrored_;
};

/// A clean sequence and what was synthesised.
struct SyntheticSequence {
  /// The frames, world frame: `hand` and `object` (`T_world_object`) at each instant.
  std::vector<transports::FrameMsg> frames;
  GraspType grasp = GraspType::kPower;
  Side side = Side::kRight;
  /// The first frame of each phase, in `Phase` order.
  std::array<std::int64_t, kNumPhases> phase_starts{};
  /// The held grasp in the object's frame (`hand_in_obj`), for the sequence's side.
  HandParams hand_in_obj;
  /// Finger segments (15: three per digit) within `touch_distance_m` of the surface in the grasp.
  int num_touching_segments = 0;
  /// The grasp's deepest penetration, millimetres.
  double max_penetration_mm = 0.0;
};

class SequenceSynthesizer {
 public:
  struct Options {
    /// Frame rate, frames per second.
    double fps = 30.0;
    /// Duration of a sequence, drawn uniformly in [min, max], seconds.
    double min_duration_s = 2.0;
    double max_duration_s = 6.0;
    /// Distance from which the hand approaches (and to which it retreats), drawn uniformly in
    /// [min, max], metres, from the grasp position along the surface normal.
    double min_approach_distance_m = 0.10;
    double max_approach_distance_m = 0.15;
    /// Relative frequencies of the grasp types power, precision and lateral (>= 0, not all 0).
    double power_weight = 0.5;
    double precision_weight = 0.3;
    double lateral_weight = 0.2;
    /// Probability of a left hand.
    double left_hand_probability = 0.5;
    /// Shape coefficients are drawn from N(0, 1) and clipped to +-this.
    double max_abs_beta = 2.0;
    /// The largest rotation of the object during the hold phase, radians.
    double max_hold_rotation_rad = 1.0;
    /// The largest translation of the object during the hold phase, metres.
    double max_hold_translation_m = 0.25;
    /// A finger segment touches the surface within this signed distance, metres.
    double touch_distance_m = 0.002;
    /// The deepest penetration of a closing step, metres, before the step is halved.
    double step_penetration_m = 0.0004;
    /// The deepest penetration of an accepted grasp, metres (`ComputePenetrationDepth`).
    double max_penetration_m = 0.001;
    /// Touching finger segments a power grasp needs.
    int min_power_segments = 3;
    /// Surface points tried before `Generate` gives up on a seed.
    int max_attempts = 12;

    /// Ok, or the first rule broken: `SequenceSynthesizer::Options::x = v. Violated constraint:
    /// ...`.
    Status Validate() const;
  };

  /// Throws `std::invalid_argument` when `options` is invalid. `model` must outlive this object.
  SequenceSynthesizer(const HandModel& model, const Options& options);
  ~SequenceSynthesizer();
  SequenceSynthesizer(const SequenceSynthesizer&) = delete;
  SequenceSynthesizer& operator=(const SequenceSynthesizer&) = delete;

  /// A sequence of `target`'s object for `seed`, its frames tagged with `stream`; `std::nullopt`
  /// when no acceptable grasp was found in `max_attempts` surface points (then try another seed).
  /// Thread-safe.
  std::optional<SyntheticSequence> Generate(const GraspTarget& target, const std::string& stream,
                                            std::uint64_t seed) const;

  const Options& options() const { return options_; }

 private:
  struct Impl;
  Options options_;
  std::unique_ptr<Impl> impl_;
};

/// The number of finger segments (of 15) with a vertex within `distance_m` of `object`'s surface,
/// or inside it, for the posed vertices of `model`'s hand.
int CountTouchingSegments(const HandModel& model, const Points3f& hand_vertices,
                          const RayScene& object, double distance_m);

}  // namespace toch::replay
