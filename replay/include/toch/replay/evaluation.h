#pragma once

/// Scoring of one recorded sequence: any method's hands against the recording's clean stream, with
/// the metrics of TOCH's evaluation (Zhou et al., ECCV 2022, Section 4.2) and of its peers.
///
/// A `SequenceScorer` is built once per recording from its clean stream and the object's mesh. It
/// poses every clean hand and computes the clean contact maps once, then scores the hands of any
/// number of methods (`Score`), one hand per clean frame, in the tracker's world frame. Per frame:
///
///   MPJPE    21 keypoints, millimetres, world frame (`MpjpeMm`);
///   MPVPE    every vertex, millimetres, world frame (`MpvpeMm`);
///   IV       the hand against the object's mesh, cm³ (`IntersectionVolumeCm3`), on the frames
///            `0, k, 2k, ...` of `iv_frame_stride = k` only: at a 1 mm pitch a frame costs tens of
///            milliseconds, the rest of the metrics well under one;
///   C-IoU    percent, the contact map of the method's hand against the clean hand's, on the
///            object's samples (`ContactIouPercent`); frames where both maps are empty are skipped;
///   pen      millimetres, the depth of the deepest hand vertex inside the object
///            (`ComputePenetrationDepth(...).max_mm`), 0 when none penetrates;
///   accel    the acceleration error of the 21 keypoints, mm/frame²
///   (`AccelerationErrorMmPerFrameSq`
///            over the whole sequence, counted as `T − 2` frames).
///
/// The object-frame metrics (IV, C-IoU, pen) take the method's world hand into the object's frame
/// with the *clean* object pose: the hand is judged against where the object really is, whatever
/// pose the tracker reported (the `tracker` noise set freezes the object during dropouts).
///
/// `ScoreFrame` gives one frame's metrics and the contact map behind its C-IoU, for pictures.
///
/// Given each frame's phase (a synthetic sequence's approach, grasp, hold, ...: `PhasesOf`,
/// recording.h), `Score` also pools the per-frame metrics by phase, to show where in an
/// interaction a method's error lies.
///
/// Each metric is returned as a sum over its frames and their count (`MetricMean`), so that means
/// over many sequences weigh every frame the same (`MetricMean::Add`).

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "toch/core/field.h"
#include "toch/core/hand_model.h"
#include "toch/core/metrics.h"
#include "toch/core/raycast.h"
#include "toch/core/sampling.h"
#include "toch/core/status.h"
#include "toch/replay/recording.h"
#include "toch/transports/messages.h"

namespace toch::replay {

/// A mean accumulated as a sum and a count.
struct MetricMean {
  double sum = 0.0;
  /// Frames (or frame-weights) summed; 0 when the metric is undefined on every frame.
  std::int64_t count = 0;

  /// The mean, or `std::nullopt` when nothing was counted.
  std::optional<double> mean() const {
    if (count == 0) return std::nullopt;
    return sum / static_cast<double>(count);
  }
  /// Pools `other`'s frames with these.
  void Add(const MetricMean& other) {
    sum += other.sum;
    count += other.count;
  }
};

/// The per-frame metrics of the frames of one phase. (IV is left out: it is computed on every
/// `iv_frame_stride`-th frame only, too few for a short phase.)
struct PhaseScores {
  MetricMean mpjpe_mm;
  MetricMean ciou_pct;
  MetricMean pen_mm;

  void Add(const PhaseScores& other);
};

/// The six metrics of one method on one or more sequences.
struct SequenceScores {
  MetricMean mpjpe_mm;
  MetricMean mpvpe_mm;
  MetricMean iv_cm3;
  MetricMean ciou_pct;
  MetricMean pen_mm;
  MetricMean accel_mm;
  /// The method's contact map (one flag per object sample) at `SequenceScorer::showcase_frame()`,
  /// empty when the sequence has no showcase frame.
  std::vector<uint8_t> showcase_contact;
  /// The metrics by phase name (`PhaseName`); empty when `Score` was given no phases.
  std::map<std::string, PhaseScores> phases;

  /// Pools every metric of `other` with these, phase by phase (the showcase map is left as it
  /// is).
  void Add(const SequenceScores& other);
};

struct SequenceScoreOptions {
  /// The intersection volume is computed on every `iv_frame_stride`-th frame (0, k, 2k, ...);
  /// 1 computes it on every frame. At least 1.
  int iv_frame_stride = 5;
  /// The voxel pitch of the intersection volume (default 1 mm).
  IntersectionVolumeOptions iv;
  /// When an object sample is in contact (default `|d| ≤ 2 mm`, TOCH's C-IoU).
  ContactOptions contact;
  /// The field behind the contact maps (only its correspondences within `contact` matter).
  FieldOptions field;
  /// Area-uniform samples of the object surface at which the contact maps are compared (the
  /// authors use 2000 per frame). At least 1.
  int num_contact_points = 2000;
  /// Seed of those samples (`SampleSurface`).
  std::uint64_t sample_seed = 0;

  /// Ok, or the first rule broken: `SequenceScoreOptions::x = v. Violated constraint: ...`;
  /// includes the nested options.
  Status Validate() const;
};

/// One hand's metrics on one clean frame, and what they were computed on (`ScoreFrame`).
struct FrameScore {
  double mpjpe_mm = 0.0;
  double mpvpe_mm = 0.0;
  /// Empty when neither this hand's nor the clean hand's contact map has a point in contact.
  std::optional<double> ciou_pct;
  /// Computed when asked for (`with_iv`).
  std::optional<double> iv_cm3;
  double pen_mm = 0.0;
  /// The hand, posed, in the world frame.
  PosedHand hand;
  /// Its vertices in the object's frame, taken there with the clean object pose.
  Points3f vertices_in_object;
  /// Its contact map over `SequenceScorer::samples()`.
  std::vector<uint8_t> contact;
};

class SequenceScorer {
 public:
  /// Poses the clean hands and computes their contact maps. `object` is the recording's object
  /// mesh in its own frame, closed and outward-oriented (the inside tests of IV and penetration
  /// need it). Throws `std::invalid_argument` for invalid options, an empty `clean` stream or an
  /// object without area. Precondition: `model` and `device` outlive the scorer.
  SequenceScorer(const HandModel& model, const RayDevice& device, const Mesh& object,
                 const std::vector<transports::FrameMsg>& clean,
                 const SequenceScoreOptions& options = {});
  ~SequenceScorer();
  SequenceScorer(const SequenceScorer&) = delete;
  SequenceScorer& operator=(const SequenceScorer&) = delete;

  /// Scores `hands_world`, one hand per clean frame, in the world frame and on any side, and pools
  /// the frames by `frame_phases` (one phase per clean frame; empty: no phases). Throws
  /// `std::invalid_argument` when the number of hands, or of phases when there are any, differs
  /// from the number of clean frames.
  SequenceScores Score(const std::vector<HandParams>& hands_world,
                       const std::vector<Phase>& frame_phases = {});

  /// The metrics of one hand (world frame, any side) on clean frame `t`, exactly as `Score`
  /// computes them frame by frame; the intersection volume only `with_iv` (`Score` asks for it on
  /// every `iv_frame_stride`-th frame). Throws `std::invalid_argument` for `t` outside the frames.
  FrameScore ScoreFrame(const HandParams& hand_world, int t, bool with_iv);

  /// The clean frame with the most object samples in contact (the first of equals), or
  /// `std::nullopt` when the clean hand touches the object in no frame: the frame to show.
  std::optional<int> showcase_frame() const { return showcase_frame_; }
  /// The clean contact map at `showcase_frame()`, empty without one.
  const std::vector<uint8_t>& showcase_clean_contact() const;
  /// The object samples the contact maps are over, in the object's frame.
  const SurfaceSamples& samples() const { return samples_; }
  int num_frames() const { return static_cast<int>(clean_.size()); }

 private:
  struct Clean {
    PosedHand hand;
    Eigen::Isometry3d T_object_world;
    std::vector<uint8_t> contact;
  };

  /// The field computer of a hand side, built on first use.
  FieldComputer& Computer(Side side);
  /// `hand`'s vertices, from the world into the object's frame of clean frame `t`.
  Points3f InObject(const Points3f& vertices_world, int t) const;

  const HandModel& model_;
  const RayDevice& device_;
  Mesh object_;
  SequenceScoreOptions options_;
  SurfaceSamples samples_;
  std::unique_ptr<FieldComputer> computers_[2];
  std::vector<Clean> clean_;
  std::optional<int> showcase_frame_;
};

}  // namespace toch::replay
