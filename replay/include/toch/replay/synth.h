#pragma once

/// Clean synthetic hand-object interaction sequences.
///
/// A sequence runs through the phases of `Phase` (recording.h): the hand approaches the object
/// from 10–15 cm with the fingers open, the fingers close until they touch the surface, the
/// object moves in the world with the hand fixed in the object's frame, then the fingers open and
/// the hand retreats.
///
/// The grasp is planned against the object's ray scene, in the object's frame
/// (grasp_planner.h): a grasp type is drawn by its weight (grasp_taxonomy.h), then surface
/// points are drawn until one lies where the object's thickness along its normal suits the type
/// and the planner's grasp there is accepted (grasp_quality.h: no hand-object intersection
/// beyond 1 mm either way, no self-penetration beyond 1 mm, no dorsal contact, the type's
/// contacts, force closure). After `max_attempts` planned attempts `Generate` gives up on the
/// seed.
///
/// The motion: the open hand approaches along a direction tilted from the surface normal by up
/// to `max_approach_tilt_rad` (the straight normal when the tilted path would touch the object),
/// the digits close along the planner's closing path, the hand carries the object during the
/// hold (a lift of `min_lift_m`..`max_lift_m` upwards in the world, then a transport and a turn,
/// all minimum-jerk, with the object fixed in the hand), the digits open and the hand retreats
/// along another such direction. A palm-support grasp holds the object from below: its object is
/// turned so that the palm faces up in the world, and it only turns about the vertical.
///
/// A regrasp (`regrasp_probability` of the sequences whose type is not palm support): before the
/// object is lifted, the hand lets go of its first grasp and takes a second one of the same type
/// elsewhere on the object, which it then holds. The digits open along the first closing path,
/// the open hand moves over the surface to the second grasp's pre-shape (lifted off the surface
/// along the mean of the two normals, by the least of 3, 6 or 9 cm that keeps the path clear),
/// and the digits close along the second path; the object stays at rest. The second grasp's
/// point has a normal within 70 degrees of the first's and lies at least 2 cm from it. This is
/// the phase `regrasp`, between `grasp` and `hold`; a sequence with no second grasp found goes on
/// without it.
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
#include "toch/replay/grasp_planner.h"
#include "toch/replay/grasp_quality.h"
#include "toch/replay/grasp_taxonomy.h"
#include "toch/replay/objects.h"
#include "toch/replay/recording.h"
#include "toch/transports/messages.h"

namespace toch::replay {

/// An object prepared for synthesis: its mesh and ray scenes of it and of its mirror image.
class GraspTarget {
 public:
  /// Builds both scenes. Precondition: the mesh is closed and outward-oriented. `device` must
  /// outlive the target.
  GraspTarget(const RayDevice& device, SynthObject object);

  const RayDevice& device() const { return *device_; }
  const SynthObject& object() const { return object_; }
  /// The scene a right hand grasps for `side`: the object for a right hand, its mirror image
  /// (`x -> -x`, winding reversed) for a left hand.
  const RayScene& scene(Side side) const { return side == Side::kRight ? right_ : mirrored_; }

 private:
  const RayDevice* device_;
  SynthObject object_;
  RayScene right_;
  RayScene mirrored_;
};

/// A clean sequence and what was synthesised.
struct SyntheticSequence {
  /// The frames, world frame: `hand` and `object` (`T_world_object`) at each instant.
  std::vector<transports::FrameMsg> frames;
  GraspType grasp = GraspType::kLargeWrap;
  Side side = Side::kRight;
  /// The phases in time order (approach, grasp, regrasp when there is one, hold, release,
  /// retreat) and the first frame of each.
  std::vector<Phase> phases;
  std::vector<std::int64_t> phase_starts;
  /// The held grasp in the object's frame (`hand_in_obj`), for the sequence's side.
  HandParams hand_in_obj;
  /// Digit segments (15: three per digit) within the contact distance of the surface in the
  /// grasp.
  int num_touching_segments = 0;
  /// The grasp's deepest penetration of the hand into the object, millimetres.
  double max_penetration_mm = 0.0;
  /// What the held grasp touches and how it holds (grasp_quality.h).
  GraspQuality quality;
};

/// Sets `header.phase_starts` and `header.phase_names` to `sequence`'s phases.
void DescribePhases(const SyntheticSequence& sequence, RecordingHeader& header);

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
    /// The grasp types' weights and thickness ranges, by `GraspType` (at least one weight > 0).
    std::array<GraspTypeOptions, kNumGraspTypes> grasp_types = DefaultGraspTypeOptions();
    /// Probability of a left hand.
    double left_hand_probability = 0.5;
    /// Shape coefficients are drawn from N(0, 1) and clipped to +-this.
    double max_abs_beta = 2.0;
    /// The approach and retreat directions tilt from the surface normal by up to this, radians.
    double max_approach_tilt_rad = 0.6;
    /// The hold lifts the object upwards in the world by a uniform draw in [min, max], metres.
    double min_lift_m = 0.05;
    double max_lift_m = 0.15;
    /// The largest rotation of the object during the hold phase, radians.
    double max_hold_rotation_rad = 1.0;
    /// The largest translation of the object during the hold phase, metres.
    double max_hold_translation_m = 0.25;
    /// The planner, with the acceptance rules.
    GraspPlanner::Options planner;
    /// Planned attempts (surface points whose thickness suits the type) before `Generate` gives
    /// up on a seed; also the attempts at a regrasp's second grasp.
    int max_attempts = 12;
    /// The share of sequences (other than palm support) that regrasp, in [0, 1].
    double regrasp_probability = 0.2;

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
  /// The grasp type is `type` when given (its weight may be 0), else drawn by the weights.
  /// Thread-safe.
  std::optional<SyntheticSequence> Generate(const GraspTarget& target, const std::string& stream,
                                            std::uint64_t seed,
                                            std::optional<GraspType> type = std::nullopt) const;

  /// A grasp type drawn by the weights of `options().grasp_types` from `seed`.
  GraspType DrawGraspType(std::uint64_t seed) const;

  const Options& options() const { return options_; }

 private:
  struct Impl;
  Options options_;
  std::unique_ptr<Impl> impl_;
};

/// The number of digit segments (of 15) with a vertex within `distance_m` of `object`'s surface,
/// or inside it, for the posed vertices of `model`'s hand.
int CountTouchingSegments(const HandModel& model, const Points3f& hand_vertices,
                          const RayScene& object, double distance_m);

}  // namespace toch::replay
