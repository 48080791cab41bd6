#pragma once

/// The quality report of a synthetic dataset's grasps, per split and grasp type.
///
/// Each sequence contributes its held grasp (the hand at the hold's first frame, measured by
/// `EvaluateGrasp`, grasp_quality.h). Per grasp type the report gives the count, the sequences
/// that regrasped, the share of
/// grasps whose palm touches (within the contact distance, 2 mm by default), the share in force
/// closure, the mean number of touching digit segments, the share of touching vertices that are
/// palmar (not dorsal, hand_anatomy.h), the grasps with a dorsal contact, and for the hand-object
/// intersection (hand vertices in the object, object vertices in the hand) and the hand's
/// self-penetration the maximum and the 99th percentile (nearest rank) over the grasps, in
/// millimetres, with the grasps beyond 1 mm.

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "toch/replay/grasp_quality.h"
#include "toch/replay/grasp_taxonomy.h"

namespace toch::replay {

/// One sequence's held grasp.
struct GraspRecord {
  std::string sequence;
  std::string object_id;
  GraspType type = GraspType::kLargeWrap;
  /// The held hand in the object's frame, for its side.
  HandParams hand_in_obj;
  /// Measured on the right hand's scene (the object's mirror image for a left hand).
  GraspQuality quality;
  /// The sequence let go of a first grasp and holds this, its second (synth.h).
  bool regrasped = false;
};

/// The figures of one grasp type (or of all, `type` empty).
struct GraspTypeFigures {
  std::string type;
  int count = 0;
  /// Sequences that regrasped before the hold.
  int regrasps = 0;
  int palm_contact = 0;
  int force_closure = 0;
  double mean_touching_segments = 0.0;
  double palmar_share = 1.0;
  int dorsal_grasps = 0;
  double hand_in_object_max_mm = 0.0, hand_in_object_p99_mm = 0.0;
  double object_in_hand_max_mm = 0.0, object_in_hand_p99_mm = 0.0;
  int intersection_over_1mm = 0;
  double self_max_mm = 0.0, self_p99_mm = 0.0;
  int self_over_1mm = 0;
};

/// The figures of `records`: one row per grasp type that occurs, in taxonomy order, then one row
/// for all of them (`type` "all").
std::vector<GraspTypeFigures> SummariseGrasps(const std::vector<GraspRecord>& records);

/// The report as a markdown section per split (a table of `SummariseGrasps`).
std::string GraspReportMarkdown(const std::map<std::string, std::vector<GraspRecord>>& by_split);

/// Writes `synth_report.json` (the figures by split, and every record's measures) and
/// `synth_report.md` under `out_dir`. Throws `std::runtime_error` naming a file that cannot be
/// written.
void WriteGraspReport(const std::filesystem::path& out_dir,
                      const std::map<std::string, std::vector<GraspRecord>>& by_split);

}  // namespace toch::replay
