#include "offline_cli.h"

#include <stdexcept>

#include "toch/core/mesh_repair.h"
#include "toch/service/wire.h"

namespace toch::app {

namespace fs = std::filesystem;

Mesh ReadRecordingObject(const replay::RecordingHeader& header, const fs::path& recording,
                         const std::string& data_dir, const std::string& mesh_override) {
  if (!mesh_override.empty()) return ReadObjectMesh(mesh_override);
  if (header.object_mesh.empty()) {
    throw std::runtime_error(recording.string() +
                             ": the header names no object mesh; pass the mesh with --object");
  }
  const fs::path root = data_dir.empty()
                            ? fs::absolute(recording).parent_path().parent_path().parent_path()
                            : fs::path(data_dir);
  const fs::path path = root / header.object_mesh;
  if (!fs::is_regular_file(path)) {
    throw std::runtime_error(recording.string() + ": the object mesh '" + path.string() +
                             "' does not exist; pass the dataset root with --data-dir or the "
                             "mesh with --object");
  }
  Mesh mesh = ReadMesh(path);
  if ((header.object_num_vertices > 0 && mesh.num_vertices() != header.object_num_vertices) ||
      (header.object_num_faces > 0 && mesh.num_faces() != header.object_num_faces)) {
    throw std::runtime_error(path.string() + ": " + std::to_string(mesh.num_vertices()) +
                             " vertices and " + std::to_string(mesh.num_faces()) +
                             " faces, but the recording's header expects " +
                             std::to_string(header.object_num_vertices) + " and " +
                             std::to_string(header.object_num_faces));
  }
  PrepareObjectMesh(mesh, path.string());
  return mesh;
}

std::vector<filter::TrackedFrame> TrackedFrames(const std::vector<transports::FrameMsg>& stream) {
  std::vector<filter::TrackedFrame> out;
  for (const transports::FrameMsg& m : stream) out.push_back(service::ToTrackedFrame(m));
  return out;
}

filter::OfflineProgress OfflineProgressBars::Callback() {
  return [this](filter::OfflineStage stage, int done, int total) {
    const int index = static_cast<int>(stage);
    if (index != stage_ || !bar_) {
      Finish();
      constexpr const char* kLabels[] = {"first pass frames", "fields", "denoiser windows",
                                         "fit problems"};
      bar_ = std::make_unique<ProgressBar>(kLabels[index], total);
      stage_ = index;
    }
    bar_->Advance(1);
    if (done == total) Finish();
  };
}

void OfflineProgressBars::Finish() {
  if (bar_) bar_->Finish();
  bar_.reset();
}

}  // namespace toch::app
