#pragma once

/// PNG figures of `toch demo`, drawn with OpenCV through toch::viz.
///
///   grasp_frames.png   one row per pictured frame of the hold, one column per hand (the
///                      tracker's, the refined, the ground truth): the hand on the object in the
///                      object's frame, the object translucent, hand vertices inside the object
///                      red, the object samples in contact with that hand green; each panel
///                      captioned with the frame's metrics;
///   contact_map.png    the object's samples at one frame seen from two sides, in contact (red)
///                      or not (grey), for each hand, titled with the C-IoU against the truth;
///   latency_cdf.png    the empirical CDF of each stage's latency, of the total and of the end
///                      to end latency over the wire, log axis.

#include <filesystem>
#include <string>
#include <vector>

#include "toch/core/mesh.h"
#include "toch/core/sampling.h"
#include "toch/filter/latency.h"
#include "toch/viz/camera.h"

namespace toch::app {

/// One picture of a hand on the object, in the object's frame.
struct GraspPanel {
  std::string title;
  /// Up to two lines under the picture.
  std::vector<std::string> caption;
  Mesh hand;
  std::vector<bool> penetrating;
  Points3f contacts;
};

/// One frame: its panels side by side, seen by one camera.
struct GraspRow {
  std::string label;
  viz::LookAtCamera camera;
  std::vector<GraspPanel> panels;
};

/// The aspect (width over height) of a panel of `WriteGraspFigure`, for its cameras.
double GraspPanelAspect();

/// Writes the grasp figure. Throws `std::runtime_error` when the file cannot be written.
void WriteGraspFigure(const std::filesystem::path& path, const std::string& heading,
                      const Mesh& object, const std::vector<GraspRow>& rows);

/// One contact map over the samples of `WriteContactFigure`.
struct ContactPanel {
  std::string title;
  std::vector<uint8_t> contact;
};

/// Writes the contact figure over `samples` of `object` (its frame), each panel from the side of
/// the ground truth's contact and from the opposite side. Throws `std::runtime_error` when the
/// file cannot be written.
void WriteContactFigure(const std::filesystem::path& path, const std::string& heading,
                        const Mesh& object, const SurfaceSamples& samples,
                        const std::vector<uint8_t>& truth, const std::vector<ContactPanel>& panels);

/// Writes the latency CDF of every stage and of `end_to_end_ns` (each frame's refined message
/// received after the frame, nanoseconds). Throws `std::runtime_error` when the file cannot be
/// written.
void WriteLatencyFigure(const std::filesystem::path& path, const std::string& heading,
                        const filter::StageLatencies& latencies,
                        const std::vector<std::int64_t>& end_to_end_ns);

}  // namespace toch::app
