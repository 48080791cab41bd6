#pragma once

/// Training data for the denoiser: TOCH fields of tracked sequences, computed once into memory,
/// cut into windows, and drawn as batches.
///
/// For each frame of a sequence the dataset computes, at the object's samples and in the object's
/// frame (each hand is moved by `inverse(T_world_object)` of its own stream):
///  - the *input* field of the noisy hand and
///  - the *target* field of the clean hand,
/// both with correspondences beyond `max_distance` dropped. Frames whose clean wrist is farther
/// than `max_wrist_distance` from the object's surface are dropped (the authors'); the kept frames
/// form runs of consecutive frames, and each run of at least `window` frames gives windows that
/// start every `stride` frames (and one that ends at the run's last frame).
///
/// Right hands are canonical: a left-hand sequence is mirrored in x, hand and object together,
/// against a mirrored copy of its object (added as `<id>@mirrored`), as the authors do.
///
/// Fields are stored sparsely (only the points with `c = 1`), so that a frame costs a few tens of
/// kilobytes.
///
/// A batch draws, per window, the encoder's points and a disjoint pool of decoder queries among
/// the object's samples. With a positive `query_radius` the queries of each frame are the pool's
/// points within that radius of an input correspondence (as the streaming denoiser queries);
/// otherwise they are a random subset of the pool, the same for the whole window (the authors').

#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "toch/core/field.h"
#include "toch/core/hand_model.h"
#include "toch/filter/network.h"

namespace toch::filter {

struct FieldDatasetOptions {
  /// Area-uniform samples drawn once per object (the authors': 8000).
  int object_samples = 8000;
  /// Seed of the object samples.
  uint64_t sample_seed = 0;
  /// Correspondences with `d` above this are dropped, in inputs and targets alike, metres.
  double max_distance = 0.10;
  /// Frames whose clean wrist is farther than this from the object's surface are dropped, metres.
  double max_wrist_distance = 0.15;
  /// Frames per window (the authors': 30).
  int window = 30;
  /// Frames between the starts of consecutive windows (the authors': 15).
  int stride = 15;
  /// Radius of the query region, metres, as `NetworkOptions::query_radius` (0: no region).
  double query_radius = 0.03;

  /// Counts are positive, distances finite and positive (`query_radius` >= 0), and
  /// `stride <= window`.
  Status Validate() const;
};

/// One frame of a tracked hand and object, in the tracker's world frame.
struct TrackedFrame {
  HandParams hand;
  /// `p_world = T_world_object * p_obj`.
  Eigen::Isometry3d T_world_object = Eigen::Isometry3d::Identity();
  /// Capture time, nanoseconds. Only the offline refinement's first pass reads it (its smoothing
  /// follows time); the training data leaves it 0.
  std::int64_t t_ns = 0;
};

/// A sequence of one object: the ground truth and the noisy tracking of it, frame by frame.
struct TrackedSequence {
  /// Shown in logs and reports.
  std::string name;
  /// The index `FieldDataset::AddObject` returned.
  int object = 0;
  std::vector<TrackedFrame> clean;
  /// Same length as `clean`.
  std::vector<TrackedFrame> noisy;
};

/// A field stored by its correspondences only.
struct SparseField {
  /// The points with `c = 1`, increasing.
  std::vector<int> index;
  /// Their `d`, metres.
  std::vector<float> d;
  /// Their `y`, 3 per point, metres.
  std::vector<float> y;

  static SparseField FromField(const TochField& field);
  /// The dense field of the first `num_points` points.
  TochField ToField(int num_points) const;
};

/// One kept frame: input and target fields at the object's samples.
struct FieldPair {
  SparseField noisy;
  SparseField clean;
  /// Per sample, 1 when it lies in the query region of the noisy field (empty when
  /// `query_radius` is 0).
  std::vector<uint8_t> query_region;
};

/// Consecutive kept frames of one sequence.
struct FieldRun {
  std::string name;
  int object = 0;
  std::vector<FieldPair> frames;
};

/// A batch of `batch x frames` frames, row-major in that order, as the network reads it.
struct FieldBatch {
  int batch = 0;
  int frames = 0;
  /// Encoder points per frame.
  int encoder_points = 0;
  /// Query slots per frame (some may be padding).
  int query_points = 0;
  /// `[batch, frames, encoder_points, kEncoderInputs]`.
  std::vector<float> encoder_inputs;
  /// `[batch, frames, query_points, kQueryGeometry]`.
  std::vector<float> query_geometry;
  /// `[batch, frames, query_points, kQueryField]`: the noisy input field at each query, `c`,
  /// `y` (3), `d`; zero on padding.
  std::vector<float> query_field;
  /// `[batch, frames, query_points, kQueryTrace]`: the trace of the noisy input field at each
  /// query (network.h; filled only for a network with `trace_decay > 0`, from the window's first
  /// frame, causal or two-sided as its variant); zero on padding.
  std::vector<float> query_trace;
  /// `[batch, frames, query_points]`: 1 for a real query, 0 for padding.
  std::vector<float> query_valid;
  /// `[batch, frames, query_points]` targets `c` (0 or 1), `d` (metres), and `y` (`x 3`,
  /// metres); zero on padding.
  std::vector<float> target_c;
  std::vector<float> target_d;
  std::vector<float> target_y;
};

struct BatchOptions {
  /// Windows per batch.
  int batch_size = 8;
  /// Apply one random rotation per window to the points and normals (the field is invariant).
  bool random_rotation = true;
  /// Probability of reversing a window in time (for the offline model only).
  double time_reversal_probability = 0.0;
};

class FieldDataset {
 public:
  /// Throws `std::invalid_argument` for invalid options.
  FieldDataset(const FieldDatasetOptions& options, const HandModel& hand);
  ~FieldDataset();
  FieldDataset(FieldDataset&&) noexcept;
  FieldDataset& operator=(FieldDataset&&) noexcept;

  /// Samples `mesh` (in its own frame) and returns its index.
  int AddObject(const std::string& id, const Mesh& mesh);
  /// Computes the fields of `sequence` and keeps its runs. Throws `std::invalid_argument` for an
  /// unknown object, streams of different lengths or a change of hand side within the sequence.
  /// Returns the number of frames kept.
  int AddSequence(const TrackedSequence& sequence);

  const FieldDatasetOptions& options() const { return options_; }
  /// The hand model whose template the fields' `y` lives on.
  const HandModel& hand() const { return *hand_; }
  int num_objects() const;
  const std::string& object_id(int object) const;
  const Mesh& object_mesh(int object) const;
  /// All `object_samples` samples of an object.
  const SurfaceSamples& object_samples(int object) const;
  const std::vector<FieldRun>& runs() const { return runs_; }
  int num_frames() const;
  int num_windows() const { return static_cast<int>(windows_.size()); }
  /// Frames seen by `AddSequence`, kept or not.
  int num_frames_seen() const { return frames_seen_; }

  /// Draws `options.batch_size` windows at random (with replacement) and their points, as
  /// `network` reads them (`encoder_points`, `query_points`). Precondition: `num_windows() > 0`
  /// and `encoder_points + query_points <= object_samples`.
  FieldBatch DrawBatch(const BatchOptions& options, const NetworkOptions& network,
                       std::mt19937_64& rng) const;

 private:
  struct Object;
  struct Window {
    int run;
    int start;
  };

  FieldDatasetOptions options_;
  const HandModel* hand_;
  std::unique_ptr<RayDevice> device_;
  std::vector<std::unique_ptr<Object>> objects_;
  std::vector<FieldRun> runs_;
  std::vector<Window> windows_;
  int frames_seen_ = 0;
};

}  // namespace toch::filter
