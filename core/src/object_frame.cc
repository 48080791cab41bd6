#include "toch/core/object_frame.h"

#include "toch/core/mirror.h"

namespace toch {

ObjectFrame::ObjectFrame(Side side, const Eigen::Isometry3d& T_world_object)
    : mirrored_(side == Side::kLeft),
      T_world_object_(mirrored_ ? MirroredPose(T_world_object) : T_world_object) {}

HandParams ObjectFrame::HandToObject(const HandModel& model, const HandParams& world) const {
  return model.Transformed(mirrored_ ? Mirrored(world) : world, T_world_object_.inverse());
}

HandParams ObjectFrame::HandToWorld(const HandModel& model, const HandParams& in_object) const {
  const HandParams world = model.Transformed(in_object, T_world_object_);
  return mirrored_ ? Mirrored(world) : world;
}

Points3f ObjectFrame::PointsToObject(const Points3f& world) const {
  // Mirroring the world points and then taking them into the mirrored object's frame equals
  // taking them into the object's frame and then mirroring: (M T M)⁻¹ M = M T⁻¹.
  const Eigen::Isometry3f T_object_world = T_world_object_.inverse().cast<float>();
  const Points3f in_world = mirrored_ ? MirroredPoints(world) : world;
  Points3f out = (in_world * T_object_world.linear().transpose()).rowwise() +
                 T_object_world.translation().transpose();
  return out;
}

Mesh ObjectFrame::ObjectMesh(Mesh mesh) const {
  return mirrored_ ? MirroredMesh(std::move(mesh)) : mesh;
}

SurfaceSamples ObjectFrame::ObjectSamples(SurfaceSamples samples) const {
  if (mirrored_) {
    samples.points = MirroredPoints(std::move(samples.points));
    samples.normals = MirroredPoints(std::move(samples.normals));
  }
  return samples;
}

}  // namespace toch
