#pragma once

/// A synthetic dataset on disk: objects, clean sequences and every noise set, by split.
///
/// Layout under the output folder (docs/DATA.md):
///   objects/<object id>.ply            every object mesh, binary PLY
///   <split>/<noise set>/<sequence>.tochrec
///   manifest.json                      objects, splits, sets, counts, seed, sigmas, raw MPJPE
///
/// Splits go by object family: `train`, `val` and `test` draw their objects from disjoint family
/// lists by default (`DefaultFamilies`), and user meshes join the split `user_mesh_split`.
/// Each sequence's seed derives from the dataset seed, its split and its index alone, so the same
/// options give the same bytes whatever the number of threads.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "toch/core/status.h"
#include "toch/replay/noise.h"
#include "toch/replay/synth.h"
#include "toch/replay/synth_report.h"

namespace toch::replay {

struct SplitOptions {
  /// Sequences to generate in this split (0 skips the split).
  int num_sequences = 0;
  /// Procedural objects per family (each with its own random dimensions).
  int objects_per_family = 1;
  /// Family names (`ObjectFamilyName`) this split draws from.
  std::vector<std::string> families;
};

struct DatasetOptions {
  /// The dataset's seed; every object, sequence and noise draw derives from it.
  std::uint64_t seed = 1;
  /// The three splits, in order train, val, test.
  SplitOptions train{
      300, 4, {"sphere", "ellipsoid", "rounded_box", "cylinder", "capsule", "cone", "torus"}};
  SplitOptions val{30, 4, {"bowl"}};
  SplitOptions test{60, 4, {"mug", "bottle"}};
  /// User meshes (any format `ReadMesh` reads, metres), repaired as every object is
  /// (`PrepareObjectMesh`), added to the split `user_mesh_split`.
  std::vector<std::filesystem::path> user_meshes;
  std::string user_mesh_split = "test";
  /// How each clean sequence is synthesised.
  SequenceSynthesizer::Options sequence;
  /// The noise sets written for every sequence.
  std::vector<NoiseSet> noise_sets = StandardNoiseSets();
  /// Every `mpjpe_frame_stride`-th frame enters the manifest's raw MPJPE of each set.
  int mpjpe_frame_stride = 5;
  /// Worker threads; 0 uses every hardware thread.
  int num_threads = 0;

  /// Ok, or the first rule broken: `DatasetOptions::x = v. Violated constraint: ...`.
  Status Validate() const;
};

/// What `GenerateDataset` wrote.
struct DatasetSummary {
  struct Split {
    int num_sequences = 0;
    std::int64_t num_frames = 0;
    std::vector<std::string> object_ids;
  };
  /// By split name.
  std::map<std::string, Split> splits;
  /// Recordings written, every set included.
  std::int64_t num_recordings = 0;
  /// The mean raw 21-keypoint MPJPE of each noise set, millimetres, by set name.
  std::map<std::string, double> raw_mpjpe_mm;
  /// Every sequence's held grasp, by split name, in sequence order.
  std::map<std::string, std::vector<GraspRecord>> grasps;
  /// Wall time of the synthesis, seconds.
  double elapsed_s = 0.0;
};

/// Writes the dataset under `out_dir` (created if needed) and returns what it wrote. `progress`
/// is called after each sequence with the number done and the total (from one thread at a time).
/// Throws `std::invalid_argument` for invalid options and `std::runtime_error` for unreadable or
/// unsuitable user meshes and failed writes, naming the file.
DatasetSummary GenerateDataset(const DatasetOptions& options, const HandModel& model,
                               const std::filesystem::path& out_dir,
                               const std::function<void(int done, int total)>& progress = {});

/// The recordings (`*.tochrec`) directly in `dir`, such as `<out_dir>/<split>/<noise set>/`,
/// sorted by name, at most `max_count` (0: all); none when `dir` is not a folder.
std::vector<std::filesystem::path> RecordingsIn(const std::filesystem::path& dir, int max_count);

}  // namespace toch::replay
