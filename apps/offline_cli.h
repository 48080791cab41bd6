#pragma once

/// Steps shared by `toch refine-offline` and `toch transfer`: locating a recording's object mesh,
/// the frames of a recording's stream, and the progress bars of the offline stages.

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "progress.h"
#include "toch/core/mesh.h"
#include "toch/filter/offline.h"
#include "toch/replay/recording.h"

namespace toch::app {

/// The mesh of `header`'s object: `mesh_override` when given, else `header.object_mesh` under the
/// dataset root `data_dir`, or, when that is empty, under the root of `toch synth`'s layout
/// (`ROOT/<split>/<set>/<name>.tochrec`: three levels above `recording`). Throws
/// `std::runtime_error` for a missing file or a mesh whose vertex and face counts differ from
/// the header's.
Mesh ReadRecordingObject(const replay::RecordingHeader& header,
                         const std::filesystem::path& recording, const std::string& data_dir,
                         const std::string& mesh_override);

/// The hands, object poses and capture times of `stream`, world frame.
std::vector<filter::TrackedFrame> TrackedFrames(const std::vector<transports::FrameMsg>& stream);

/// One progress bar per offline stage, each started when its stage reports first.
class OfflineProgressBars {
 public:
  filter::OfflineProgress Callback();
  /// Finishes the bar still open.
  void Finish();

 private:
  std::unique_ptr<ProgressBar> bar_;
  int stage_ = -1;
};

}  // namespace toch::app
