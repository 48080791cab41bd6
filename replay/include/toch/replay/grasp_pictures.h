#pragma once

/// The grasps of a synthesised dataset that `toch synth --render` pictures: the first few of
/// each grasp type, ready to draw (viz/grasp_sheet.h).
///
/// Grasps are taken in taxonomy order of type, and within a type from the test split first, then
/// val, then train, in sequence order. Each is posed in its object's frame (metres), with the
/// contact points of its quality measurement: those were measured on the right hand's scene, so
/// a left hand's are mirrored (`x → −x`) back into the object's frame.

#include <filesystem>
#include <string>
#include <vector>

#include "toch/core/hand_model.h"
#include "toch/core/mesh.h"
#include "toch/replay/dataset.h"

namespace toch::replay {

struct GraspPicture {
  GraspType type = GraspType::kLargeWrap;
  /// "<type>_<sequence>": a file name stem.
  std::string name;
  /// "<type>  <sequence>".
  std::string caption;
  Mesh object;
  Mesh hand;
  Points3f contacts;
};

/// At most `per_type` grasps of each type of `summary`, their object meshes read from
/// `data_dir/objects/<object id>.ply` and their hands posed by `model`. Throws
/// `std::runtime_error` for an object mesh that cannot be read. Precondition: `per_type >= 0`.
std::vector<GraspPicture> SelectGraspPictures(const DatasetSummary& summary, const HandModel& model,
                                              const std::filesystem::path& data_dir, int per_type);

}  // namespace toch::replay
