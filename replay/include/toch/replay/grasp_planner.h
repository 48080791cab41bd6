#pragma once

/// A grasp planner that closes the hand as a person does, then refines the grasp by
/// optimisation.
///
/// One attempt (`Plan`) at a surface point `p` with outward normal `n`, in the frame of the
/// object's scene, for a right hand of shape `betas`:
/// 1. Pre-shape and orientation. The type (grasp_taxonomy.h) draws an open pre-shape and turns
///    the hand so that its approach direction (the palm normal, or between palm and thumb side for
///    `lateral`) points along `-n`. Wraps align the knuckle line with the object's long axis
///    (its largest principal axis, projected on the tangent plane) so that the fingers wrap
///    round it; the other types take a random roll about `n`.
/// 2. Approach. Power types (wraps, power sphere, palm support) move in until the palm's palmar
///    surface touches (one ray per palm vertex along `-n`); a digit that would then penetrate is
///    opened to its extension limit, and the attempt fails if it still does. The other types move
///    in until their first vertex is `clearance` away from the surface; for the pinch and the
///    tripod the pinching digits' distal segments are left out of that test and must pass beside
///    the object, so that it ends up between them.
/// 3. Per-joint closing (GraspIt!'s autograsp). The type's closing joints flex by steps; a step
///    that takes a digit more than `step_penetration_m` into the object, or into another part of
///    the hand (hand_anatomy.h), is halved, and below `kMinStep` the segments it hit stop. A
///    segment that touches (within half the contact distance) stops its own joint and those
///    proximal to it; the joints distal to it keep closing, so fingers wrap. A joint stops at its
///    type's closing limit.
///    A closed grasp whose palm (for the power types) or pads (for the precision and lateral
///    types) are more than 15 mm from the surface is rejected without refinement.
/// 4. Refinement (Ceres, as DexGraspNet's energies, on the 20 joint angles and the wrist's pose,
///    the angles bounded by their anatomical limits): attraction of the type's contact regions
///    (the palm, the pads of its segments) onto the surface, object penetration, self-penetration,
///    a force-closure energy (the norm of the grasp matrix applied to the contact normals,
///    `‖Σ [n_i ; (x_i − c) × n_i / r]‖`) and a prior towards the closed hand. The surface is
///    linearised at the closest points (point-to-plane) and re-linearised between rounds. The
///    refined grasp replaces the closed one when it passes acceptance or the closed one does not.
/// 5. Evaluation (grasp_quality.h).
///
/// Deterministic for a seed; thread-safe.

#include <cstdint>
#include <optional>
#include <vector>

#include "toch/core/hand_model.h"
#include "toch/core/raycast.h"
#include "toch/core/status.h"
#include "toch/replay/grasp_quality.h"
#include "toch/replay/grasp_taxonomy.h"
#include "toch/replay/hand_anatomy.h"

namespace toch::replay {

/// A planned grasp of a right hand, in the scene's frame.
struct PlannedGrasp {
  GraspType type = GraspType::kLargeWrap;
  /// The hand from the open pre-shape at the approach's end to the grasp, one entry per closing
  /// step (the last the refined grasp); the shape is the same in all.
  std::vector<HandParams> closing;
  /// The surface point and outward normal the attempt started from.
  Vec3d point = Vec3d::Zero();
  Vec3d normal = Vec3d::UnitZ();
  GraspQuality quality;
  bool accepted = false;
};

class GraspPlanner {
 public:
  struct Options {
    /// The deepest penetration of a closing step (into the object or the hand), metres.
    double step_penetration_m = 0.0004;
    /// Rounds of the refinement (0: none); each re-linearises the surface.
    int refine_rounds = 2;
    /// Iterations of Ceres per round.
    int refine_iterations = 12;
    /// The acceptance rules.
    GraspQualityOptions quality;

    /// Ok, or the first rule broken: `GraspPlanner::Options::x = v. Violated constraint: ...`.
    Status Validate() const;
  };

  /// Throws `std::invalid_argument` for invalid options. `model` must outlive the planner.
  GraspPlanner(const HandModel& model, const Options& options);

  /// One attempt at `point` (on the scene's surface) with outward unit `normal`; `std::nullopt`
  /// when the hand cannot be placed there (it would start inside, or the palm misses). The
  /// result says whether it was accepted. `device` builds the hand's scene for the evaluation.
  std::optional<PlannedGrasp> Plan(const RayScene& scene, const RayDevice& device, GraspType type,
                                   const std::array<double, kNumBetas>& betas, const Vec3d& point,
                                   const Vec3d& normal, std::uint64_t seed) const;

  const HandAnatomy& anatomy() const { return anatomy_; }
  const Options& options() const { return options_; }

 private:
  const HandModel& model_;
  Options options_;
  HandAnatomy anatomy_;
};

}  // namespace toch::replay
