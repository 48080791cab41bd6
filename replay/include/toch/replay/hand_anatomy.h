#pragma once

/// The hand's anatomy for grasping: joint angles with anatomical limits, the hand's parts, the
/// palmar side of its surface, and its self-penetration.
///
/// Joint angles: each digit's joints flex, and its base joint abducts, about the axes of
/// core/hand_joints.h, within the anatomical limits defined there (one definition, shared with
/// the fits of observed keypoints).
///
/// Parts. A vertex belongs to the joint with its largest skinning weight: the palm (joint 0) or a
/// digit's segment. Two parts are adjacent when one is the other's parent, and the palm and the
/// thumb's proximal phalanx are too: they share the first web space, which the palm's convex
/// hull spans (the thumb's distal phalanx is tested against the palm).
///
/// The palmar side. Each part has a palmar direction at rest: -y for the palm, `flexion_axis ×
/// bone` for a digit's segment (the direction in which flexing moves it; -y for a finger). A
/// vertex is dorsal (the back of the hand, a nail) when its rest normal makes an angle of more
/// than 120° with its part's palmar direction (`kDorsalCosine`); the sides of the digits, such as
/// the index finger's radial side that a lateral pinch uses, are not dorsal.
///
/// Self-penetration. A vertex penetrates another part when it lies inside that part's convex
/// hull, approximated from outside by the 162-direction discrete-orientation polytope of the
/// part's posed vertices; its depth is the smallest distance to that polytope's faces. Parts
/// adjacent to the vertex's own part, and its own, are not tested (the skin folds at a joint).
/// The polytope is slightly larger than the hull, so the depth is an upper bound on convex parts.

#include <array>
#include <vector>

#include "toch/core/hand_joints.h"
#include "toch/core/hand_model.h"

namespace toch::replay {

using toch::AbductionRange;
using toch::FlexionRange;
using toch::JointOf;
using toch::JointRange;
using toch::kNumDigits;
using toch::kThumb;
/// The palm's part (joint 0).
inline constexpr int kPalmPart = 0;

/// The rest normal of a dorsal vertex has a cosine below this with its part's palmar direction.
inline constexpr double kDorsalCosine = -0.5;

struct DigitAngles {
  /// Flexion of joints 0, 1, 2, radians.
  std::array<double, 3> flexion{};
  /// Abduction of joint 0, radians.
  double abduction = 0.0;
};
/// The articulation of the five digits, in MANO's digit order.
using Articulation = std::array<DigitAngles, kNumDigits>;

/// `angles` with every angle clamped to its range.
Articulation Clamped(Articulation angles);

/// How deep the hand reaches into itself.
struct SelfPenetration {
  /// The deepest vertex inside another, non-adjacent part, metres; 0 when none is.
  double max_depth_m = 0.0;
  /// Vertices inside another, non-adjacent part.
  int num_vertices = 0;
  /// The deepest vertex and the part it is inside, or -1.
  int vertex = -1;
  int part = -1;
};

class HandAnatomy {
 public:
  /// Derives the axes, parts and palmar sides of `model` at rest. `model` must outlive this.
  explicit HandAnatomy(const HandModel& model);

  /// Writes the articulation `pose[3:48]` of `angles` into `params` (the global orientation,
  /// translation and shape are kept). The angles are not clamped.
  void SetArticulation(const Articulation& angles, HandParams& params) const;

  /// The part of vertex `v` (0: palm, `JointOf(digit, segment)`: a segment).
  int PartOf(int v) const { return part_of_[static_cast<std::size_t>(v)]; }
  /// The vertices of each of the 16 parts.
  const std::array<std::vector<int>, kNumJoints>& part_vertices() const { return parts_; }
  /// Whether parts `a` and `b` are equal or adjacent (see the file comment).
  bool Adjacent(int a, int b) const;
  /// The cosine of vertex `v`'s rest normal with its part's palmar direction.
  double PalmarCosine(int v) const { return palmar_cosine_[static_cast<std::size_t>(v)]; }
  bool IsDorsal(int v) const { return PalmarCosine(v) < kDorsalCosine; }
  /// The palm's palmar surface: palm vertices whose rest normal is within 60° of -y, and the
  /// thenar eminence (the thumb metacarpal's pads).
  const std::vector<int>& palm_surface() const { return palm_surface_; }
  /// The pads of each part: its vertices within 60° of its palmar direction.
  const std::array<std::vector<int>, kNumJoints>& pads() const { return pads_; }

  /// The self-penetration of a posed hand (`vertices` of this model, any frame).
  SelfPenetration Measure(const Points3f& vertices) const;
  /// For each part in `parts`, the depth of its deepest vertex inside another, non-adjacent
  /// part, metres (0 when none is inside); the other entries are 0.
  std::array<double, kNumJoints> PartDepths(const Points3f& vertices,
                                            const std::vector<int>& parts) const;
  /// The depth of vertex `v` inside part `part`'s polytope, metres: positive inside, and outside
  /// minus the largest distance to a face plane (a lower bound on the distance).
  double Depth(const Points3f& vertices, int v, int part) const;
  /// `Depth` of each vertex of `query` inside part `part`, the polytope built once.
  std::vector<double> Depths(const Points3f& vertices, const std::vector<int>& query,
                             int part) const;

  const HandModel& model() const { return model_; }

 private:
  /// Measures the vertices of `parts` against every non-adjacent part; `depths` (if not null)
  /// receives each queried part's deepest depth.
  SelfPenetration MeasureParts(const Points3f& vertices, const std::vector<int>& parts,
                               std::array<double, kNumJoints>* depths) const;

  const HandModel& model_;
  JointAxes axes_;
  std::vector<int> part_of_;
  std::array<std::vector<int>, kNumJoints> parts_;
  std::vector<double> palmar_cosine_;
  std::vector<int> palm_surface_;
  std::array<std::vector<int>, kNumJoints> pads_;
  std::vector<Vec3d> directions_;
};

}  // namespace toch::replay
