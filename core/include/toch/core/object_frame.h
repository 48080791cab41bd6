#pragma once

/// The frame the refiner works in, and the one way into it and back.
///
/// TOCH is object-centric: the hand is re-expressed in the frame of the object it handles, where
/// the field lives and where a held object's hand stands still. Right hands are canonical: a left
/// hand is mirrored (`x → −x`, mirror.h and hand_params.h) together with the object and its pose,
/// which makes it a right hand against the mirrored object. The refiner, the offline refiner, the
/// training data and the training's smoothing all go through this class, so that they agree.
///
/// Frames: `T_world_object` maps object coordinates to world coordinates,
/// `p_world = T_world_object · p_obj`. Units: metres.

#include <Eigen/Geometry>

#include "toch/core/hand_model.h"
#include "toch/core/hand_params.h"
#include "toch/core/mesh.h"
#include "toch/core/sampling.h"

namespace toch {

class ObjectFrame {
 public:
  /// The frame of the object at `T_world_object`, for a hand of `side`.
  ObjectFrame(Side side, const Eigen::Isometry3d& T_world_object);
  /// A right hand's, with the object at the world's origin.
  ObjectFrame() : ObjectFrame(Side::kRight, Eigen::Isometry3d::Identity()) {}

  /// Whether the hand is a left one, handled as a mirrored right one.
  bool mirrored() const { return mirrored_; }
  /// The object's pose in the world as this frame sees it: mirrored for a left hand.
  const Eigen::Isometry3d& T_world_object() const { return T_world_object_; }

  /// The hand `world` (of this frame's side, world frame) as a right hand in the object's frame.
  HandParams HandToObject(const HandModel& model, const HandParams& world) const;
  /// The right hand `in_object` back in the world frame, on this frame's side: the inverse of
  /// `HandToObject`.
  HandParams HandToWorld(const HandModel& model, const HandParams& in_object) const;

  /// World points (the posed hand's vertices, say) in the object's frame, mirrored for a left
  /// hand: where the mirrored object's points are.
  Points3f PointsToObject(const Points3f& world) const;

  /// The object's own geometry as this frame sees it: mirrored (and, for a mesh, its winding
  /// reversed) for a left hand, unchanged for a right one.
  Mesh ObjectMesh(Mesh mesh) const;
  SurfaceSamples ObjectSamples(SurfaceSamples samples) const;

 private:
  bool mirrored_;
  Eigen::Isometry3d T_world_object_;
};

}  // namespace toch
