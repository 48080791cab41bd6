#pragma once

/// Inference with a trained TOCH denoiser (network.h), for the refiner: plain value types in and
/// out, the network behind a pimpl.
///
/// A weights file holds the network's options (as JSON) and its parameters. Both denoisers read
/// the noisy field of a frame at an object's points (`ObjectGeometry`) and return the denoised
/// field at the same points. Points that are not queried (those farther than the model's
/// `query_radius` from every point with input `c = 1`) come back with `c_prob = 0`.

#include <cstdint>
#include <filesystem>
#include <memory>
#include <vector>

#include "toch/core/field.h"
#include "toch/filter/network.h"

namespace toch::filter {

/// The noisy TOCH field of one frame at the object's points, in the object's point order.
using FieldFrame = TochField;

/// The denoised field of one frame at the object's points.
struct DenoisedField {
  /// `N` probabilities that each point has a correspondence; 0 where not queried.
  Eigen::VectorXf c_prob;
  /// `N` signed distances along the normal, metres; 0 where not queried.
  Eigen::VectorXf d;
  /// `N x 3` corresponding points on the canonical template, metres; 0 where not queried.
  Points3f y;
  /// The points the decoder evaluated, increasing.
  std::vector<int> queried;

  int size() const { return static_cast<int>(c_prob.size()); }
  /// The field with `c = 1` where `c_prob > threshold`, and `d`, `y` there (zero elsewhere).
  TochField ToField(float threshold = 0.5f) const;
  /// `field` itself, undenoised: `c_prob` is its `c` (0 or 1), `d` and `y` as they are, every
  /// point queried. `FromField(f).ToField(t)` is `f` for any `t` in [0, 1).
  static DenoisedField FromField(const TochField& field);
};

/// How `StreamingDenoiser::Step` computes the network: the same arithmetic either way, to float
/// rounding (filter_network_test.cc).
enum class DenoiserBackend {
  /// Eigen, on the parameters copied once: about 4 times faster for the shipped model, whose
  /// step is many small products on which LibTorch spends its time per operator.
  kEigen,
  /// LibTorch's modules, as training runs them: the reference.
  kLibTorch,
};

struct DenoiserOptions {
  /// Torch's intra-op threads (a process-wide setting); 0 leaves it as it is.
  int num_threads = 1;
  /// The streaming step's backend (the offline denoiser always runs LibTorch).
  DenoiserBackend backend = DenoiserBackend::kEigen;
  /// At most this many decoder queries per frame (the nearest to the hand first are not
  /// preferred: a seeded random subset); 0 queries every eligible point.
  int max_queries = 0;
  /// Seed of the choice of the encoder's points among the object's points.
  uint64_t seed = 0;

  /// `num_threads` and `max_queries` are >= 0.
  Status Validate() const;
};

/// Reads a weights file: the options and the parameters. Throws `std::runtime_error` naming the
/// file when it is missing or malformed.
NetworkOptions ReadNetworkOptions(const std::filesystem::path& weights);

/// A model's weights, loaded once and shared read-only by the denoisers of any number of streams,
/// from any number of threads (each denoiser keeps its own state: the object, the recurrent
/// state). A service loads them at start, so that a new stream costs no load time.
class DenoiserWeights {
 public:
  /// Reads `weights` and applies `options.num_threads` (process-wide). Throws
  /// `std::runtime_error` for a missing or malformed file, `std::invalid_argument` for invalid
  /// options.
  static std::shared_ptr<const DenoiserWeights> Load(const std::filesystem::path& weights,
                                                     const DenoiserOptions& options = {});
  ~DenoiserWeights();

  const NetworkOptions& network() const;
  const std::filesystem::path& path() const;


 private:
  friend class StreamingDenoiser;
  friend class OfflineDenoiser;
  struct Impl;
  DenoiserWeights();
  std::unique_ptr<Impl> impl_;
};

/// The causal denoiser, stepped one frame at a time. The encoder's PointNet feature of each frame
/// is computed once, when the frame arrives; the GRUs' hidden states carry the past. A step costs
/// the same whatever the number of frames seen.
class StreamingDenoiser {
 public:
  /// Loads a `kStreaming` model. Throws `std::runtime_error` for a missing or malformed file or an
  /// offline model, `std::invalid_argument` for invalid options.
  explicit StreamingDenoiser(const std::filesystem::path& weights,
                             const DenoiserOptions& options = {});
  /// The same with weights loaded once (`options.num_threads` is not applied again). Throws
  /// `std::runtime_error` for an offline model, `std::invalid_argument` for null weights or
  /// invalid options.
  StreamingDenoiser(std::shared_ptr<const DenoiserWeights> weights,
                    const DenoiserOptions& options = {});
  ~StreamingDenoiser();
  StreamingDenoiser(StreamingDenoiser&&) noexcept;
  StreamingDenoiser& operator=(StreamingDenoiser&&) noexcept;

  /// Sets the object (and resets the state). Everything that depends only on the object (the
  /// normalised points, the encoder's subset, the query neighbourhoods, the point half of the
  /// decoder's first layer) is computed here, once.
  void SetObject(const ObjectGeometry& object);
  /// Forgets the past frames: the next `Step` starts a new sequence.
  void Reset();
  /// Denoises the next frame. Precondition: `SetObject` was called and `noisy` has the object's
  /// point count.
  DenoisedField Step(const FieldFrame& noisy);

  const NetworkOptions& network() const;

 private:
  struct Impl;
  /// `Step` with `DenoiserBackend::kEigen`.
  DenoisedField StepEigen(const FieldFrame& noisy);
  std::unique_ptr<Impl> impl_;
};

/// The denoiser over a whole window of frames at once: the authors' bidirectional model, or a
/// streaming model unrolled over the window (which gives what `StreamingDenoiser::Step` gives
/// frame by frame, from a reset state).
class OfflineDenoiser {
 public:
  /// Loads either variant. Throws as `StreamingDenoiser`.
  explicit OfflineDenoiser(const std::filesystem::path& weights,
                           const DenoiserOptions& options = {});
  /// The same with weights loaded once, as `StreamingDenoiser`'s.
  OfflineDenoiser(std::shared_ptr<const DenoiserWeights> weights,
                  const DenoiserOptions& options = {});
  ~OfflineDenoiser();
  OfflineDenoiser(OfflineDenoiser&&) noexcept;
  OfflineDenoiser& operator=(OfflineDenoiser&&) noexcept;

  /// Denoises `window` (the authors train on 30 frames). Precondition: every frame has the
  /// object's point count.
  std::vector<DenoisedField> Run(const ObjectGeometry& object,
                                 const std::vector<FieldFrame>& window);

  /// Encodes `window` at `encoder_object`'s points and decodes at `query_object`'s points: grasp
  /// transfer (paper §4.5). Each object is normalised by its own centre and radius. The decoder
  /// queries, per frame, the points of `query_object` within the model's `query_radius` (metres)
  /// of a point of `encoder_object` with `c = 1` (every point when the radius is 0), capped as
  /// `Run`'s. `query_window` holds the input fields at `query_object`'s points (the same hands
  /// against the query object), which a model with `decoder_reads_input` reads at its queries.
  /// The fields come back at `query_object`'s points. Throws `std::invalid_argument` unless
  /// every frame of `window` has `encoder_object`'s point count and `query_window` has as many
  /// frames, each of `query_object`'s point count.
  std::vector<DenoisedField> Run(const ObjectGeometry& encoder_object,
                                 const std::vector<FieldFrame>& window,
                                 const ObjectGeometry& query_object,
                                 const std::vector<FieldFrame>& query_window);

  const NetworkOptions& network() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace toch::filter
