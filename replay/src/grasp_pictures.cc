#include "toch/replay/grasp_pictures.h"

namespace toch::replay {

std::vector<GraspPicture> SelectGraspPictures(const DatasetSummary& summary, const HandModel& model,
                                              const std::filesystem::path& data_dir, int per_type) {
  std::vector<GraspPicture> out;
  for (GraspType type : AllGraspTypes()) {
    int taken = 0;
    for (const char* split : {"test", "val", "train"}) {
      const auto records = summary.grasps.find(split);
      if (records == summary.grasps.end()) continue;
      for (const GraspRecord& r : records->second) {
        if (r.type != type || taken >= per_type) continue;
        GraspPicture p;
        p.type = type;
        p.name = std::string(GraspTypeName(type)) + "_" + r.sequence;
        p.caption = std::string(GraspTypeName(type)) + "  " + r.sequence;
        p.object = ReadMesh(data_dir / "objects" / (r.object_id + ".ply"));
        p.hand = model.PosedMesh(r.hand_in_obj);
        const float mirror = r.hand_in_obj.side == Side::kLeft ? -1.0f : 1.0f;
        p.contacts.resize(static_cast<Eigen::Index>(r.quality.contacts.size()), 3);
        for (std::size_t i = 0; i < r.quality.contacts.size(); ++i) {
          const Vec3d& c = r.quality.contacts[i].point;
          p.contacts.row(static_cast<Eigen::Index>(i)) =
              Eigen::RowVector3f(mirror * static_cast<float>(c.x()), static_cast<float>(c.y()),
                                 static_cast<float>(c.z()));
        }
        out.push_back(std::move(p));
        ++taken;
      }
    }
  }
  return out;
}

}  // namespace toch::replay
