#pragma once

/// What a grasp touches and how it holds, and whether `toch synth` accepts it.
///
/// A hand vertex touches the object when its signed distance to the surface is at most
/// `contact_distance_m` (negative inside). A part (the palm or a digit's segment, hand_anatomy.h)
/// touches when one of its vertices does. The palm touches when a vertex of its palmar surface
/// (with the thenar eminence, `HandAnatomy::palm_surface`) does. Each touching part gives up to `max_contacts_per_part` contacts (its touching vertices,
/// spread by farthest-point selection), each at the closest surface point with the surface's
/// normal there; these decide force closure (force_closure.h), torques about the object's
/// bounding-box centre divided by its bounding radius. The thumb opposes a finger when a thumb
/// contact's normal and a finger contact's normal make more than 120° (cosine below -0.5).
///
/// A grasp is accepted (`Accepted`) when no hand vertex is deeper than `max_penetration_m`
/// inside the object and no object vertex deeper than that inside the hand, the hand penetrates
/// itself by at most `max_self_penetration_m`, no touching vertex is dorsal, it has its type's
/// required contacts (grasp_taxonomy.h) and, where the type requires it, force closure at
/// `force_closure.friction`.
///
/// Frames: everything is in the object's (or its mirror image's) frame, the hand a right hand.

#include <array>
#include <vector>

#include "toch/core/hand_params.h"
#include "toch/core/raycast.h"
#include "toch/core/status.h"
#include "toch/replay/force_closure.h"
#include "toch/replay/grasp_taxonomy.h"
#include "toch/replay/hand_anatomy.h"

namespace toch::replay {

struct GraspQualityOptions {
  /// A hand vertex touches within this signed distance of the surface, metres.
  double contact_distance_m = 0.002;
  /// Contacts kept per touching part for the force-closure test.
  int max_contacts_per_part = 4;
  /// The deepest accepted hand-object intersection, both ways, metres.
  double max_penetration_m = 0.001;
  /// The deepest accepted self-penetration, metres (hand_anatomy.h).
  double max_self_penetration_m = 0.001;
  ForceClosureOptions force_closure;

  /// Ok, or `GraspQualityOptions::x = v. Violated constraint: ...`.
  Status Validate() const;
};

struct GraspQuality {
  /// Which of the 16 parts touch (0: the palm's palmar surface; `JointOf(d, k)`: a segment).
  std::array<bool, kNumJoints> touches{};
  /// Touching digit segments (of 15).
  int num_touching_segments = 0;
  bool palm_contact = false;
  bool thumb_opposition = false;
  bool force_closure = false;
  /// The type's required contacts (grasp_taxonomy.h) are there.
  bool required_contacts = false;
  /// Touching hand vertices, and those of them that are dorsal.
  int num_contact_vertices = 0;
  int num_dorsal_contact_vertices = 0;
  /// The deepest hand vertex inside the object and object vertex inside the hand, metres.
  double hand_in_object_m = 0.0;
  double object_in_hand_m = 0.0;
  /// The deepest self-penetration, metres.
  double self_penetration_m = 0.0;
  /// The contacts of the force-closure test.
  std::vector<GraspContact> contacts;
};

/// The signed distance of `p` to the closed surface of `scene`, negative inside, metres;
/// `+inf` beyond `max_distance_m`. Within 3 mm of the surface, or where the closest point lies
/// on an edge, the sign is `RayScene::Contains`' vote; farther, the closest face's side.
double SignedDistance(const RayScene& scene, const Vec3f& p, float max_distance_m = 0.03f);

/// Measures the right hand `hand` (of `anatomy`'s model) on `object` for a grasp of `type`.
/// `device` builds the posed hand's scene for the object-in-hand test.
GraspQuality EvaluateGrasp(const HandAnatomy& anatomy, const HandParams& hand,
                           const RayScene& object, const RayDevice& device, GraspType type,
                           const GraspQualityOptions& options);

/// Whether `quality` passes every rule of the file comment for `type`.
bool Accepted(const GraspQuality& quality, GraspType type, const GraspQualityOptions& options);

}  // namespace toch::replay
