#pragma once

/// The online refiner of one stream: one tracked frame in, one corrected frame out, causally.
///
///   tracked frame (world) ─► hand in the object's frame ─► TOCH field (Embree)
///        ─► streaming denoiser step (LibTorch, GRU state carried) ─► warm-started fit (Ceres)
///        ─► corrected hand, back in the world frame
///
/// Everything between entry and exit happens in the object's frame, where the field lives and
/// where a held object's hand stands still. Left hands are mirrored (`x → −x`) on the way in,
/// together with the object and its pose, and mirrored back on the way out (fitter.h).
///
/// **Causal window.** The refiner keeps the last `window` frames: their noisy fields and the
/// parameters that went out. It resets on a gap in time, a change of object or a change of side.
/// After a reset the first `warmup_frames` go out as `kPassthrough` (the tracker's own frame)
/// while the denoiser's recurrent state fills; those frames still step the network.
///
/// **Lookahead.** With `lookahead = L > 0`, frame `t` goes out when frame `t + L` has arrived, and
/// the window `[t + L − window + 1, t + L]` is denoised as a whole by the offline (bidirectional)
/// model: `L` frames of latency for the future's evidence. `L = 0` is strictly causal.
///
/// **Smoothing in the object's frame** (optional, `smooth`). Before the field is computed, the
/// tracked hand, re-expressed in the object's frame, goes through a One Euro filter
/// (one_euro.h) that restarts with the window. A held object's hand stands still in that frame,
/// so the filter removes the tracker's jitter without the lag it shows in the world frame while
/// the object moves. The finger joints may have their own cut-off (`articulation_min_cutoff_hz`)
/// for a tracker whose fingers jitter more than its wrist. While the hand is in contact (the
/// previous frame's denoised field had contact and its tracked hand was near the object, below),
/// the cut-offs are scaled down (`contact_cutoff_scale`). The field, the network and the fit's
/// prior then start from the smoothed hand; passthrough and degraded frames still send the
/// tracker's own frame.
///
/// **Fusion by the stream's noise** (`fusion`, field_fusion.h). The fit follows a blend of the
/// observed field and the denoised one, the network's share growing with the stream's own
/// jitter (estimated from the unsmoothed hand in the object's frame over the last frames): a
/// noisy tracker's hand is corrected by the learned prior, a nearly clean one is left where it
/// was instead of being pulled toward the learned grasps. The share restarts with the window.
///
/// **Near the object.** The tracked hand is near the object while its own field (that of the
/// smoothed tracked hand) has a correspondence within the fit's correspondence gate (below;
/// always, without a gate). A hand away from the object gives the denoiser no share, and its
/// smoothing is not held at the in-contact cut-offs: the causal denoiser keeps a grasp for a
/// few frames after the hand has let go, and the fit and the filter had followed that memory
/// instead of the retreating hand.
///
/// **A bound on the correction** (`bound`, correction_bound.h). A refined hand may lie no farther
/// from the tracked hand (MPJPE, in the object's frame) than the stream's own noise allows,
/// `D₀ + k·σ_s`; a larger correction is scaled back toward the tracked hand, smoothly. σ_s is
/// estimated as for the fusion, from the unsmoothed hand, and restarts with the window; until it
/// can be estimated the bound is `D₀`.
///
/// **A gate that follows the noise** (`gate`, correspondence_gate.h). The fit drops the
/// correspondences whose target lies farther than `G₀ + k·σ_s` from the tracked hand (σ_s as the
/// bound takes it): after a release the denoiser's field holds the contact for a few frames, and
/// a tighter gate for a cleaner tracker lets the hand leave with its tracker.
///
/// **No object.** A frame with no object, or one whose object is not in the library, has nothing
/// to correct the hand against: it goes out at once as `kPassthrough`, its hand smoothed in the
/// world frame by a One Euro filter of its own (`free_hand_smoothing`, with `smooth`; the
/// tracker's own hand without), and the window resets, as at any change of object. A free hand
/// moves in the world, so that filter follows speed closely: it removes jitter at rest without
/// lagging a moving hand.
///
/// **Hand models.** Each side is posed with its model of the `HandSet` (hand_set.h). The field's
/// `y` is computed on that model's template and carried onto the network's template and back
/// (template_map.h) when the weights were trained on another hand.
///
/// **Observed hands.** A frame may give the hand as keypoints or vertices instead of parameters
/// (`StreamFrame::observation`). The refiner's `HandObservationFitter` turns it into parameters
/// first (hand_observation_fitter.h), per side, warm-started, and resets it with the stream (a
/// gap or time going backwards; not at a change of object, which leaves the hand as it was);
/// from there on the fitted hand is the tracker's hand, passthrough frames included. The
/// answer then carries the corrected hand's keypoints (for keypoints) or vertices (for vertices,
/// or on request), posed with the side's model. That fit's time is `StageTimes::observation_ns`.
///
/// **Status.** `kRefined` is a converged fit's output. `kDegraded` is a fit that fell short: after
/// one that ran out of budget, its best point (the solver's, which passed the same checks as a
/// converged fit: fitter.h), bounded as a refined frame is; after one that diverged, the tracker's
/// frame. Either way the next frame warm-starts from what went out, and the stream goes on.

#include <chrono>
#include <deque>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "toch/core/field.h"
#include "toch/core/hand_model.h"
#include "toch/core/hand_observation.h"
#include "toch/core/hand_set.h"
#include "toch/core/object_frame.h"
#include "toch/core/sampling.h"
#include "toch/filter/correction_bound.h"
#include "toch/filter/correspondence_gate.h"
#include "toch/filter/denoiser.h"
#include "toch/filter/field_fusion.h"
#include "toch/filter/fitter.h"
#include "toch/filter/hand_observation_fitter.h"
#include "toch/filter/one_euro.h"

namespace toch::filter {

/// A frame of one stream from a tracker, in the tracker's world frame.
struct StreamFrame {
  std::string stream;
  std::uint64_t seq = 0;
  /// Capture time, nanoseconds.
  std::int64_t t_ns = 0;
  HandParams hand;
  /// The object the hand handles; empty when the tracker sent none.
  std::string object_id;
  /// The object's pose, `p_world = T_world_object · p_obj`.
  Eigen::Isometry3d T_world_object = Eigen::Isometry3d::Identity();
  /// The hand as keypoints or vertices, when the tracker gave no parameters: `hand` then holds
  /// only the side and, when `observation->shape_given`, the shape.
  std::optional<HandObservation> observation;
  /// Whether the answer carries the corrected hand's vertices (always for a vertex observation).
  bool return_vertices = false;
};

enum class FrameStatus { kRefined, kPassthrough, kDegraded };

/// Why a frame went out uncorrected as `kPassthrough`: the window filling after a (re)start, a
/// frame that names no object, or one whose object is not registered.
enum class PassthroughReason { kNone, kWarmup, kNoObject, kUnknownObject };

/// "warmup", "no_object", "unknown_object"; empty for `kNone`.
std::string_view PassthroughReasonName(PassthroughReason reason);

/// "refined", "passthrough" or "degraded".
std::string_view FrameStatusName(FrameStatus status);

/// Wall-clock time of each stage of one frame, nanoseconds.
struct StageTimes {
  std::int64_t field_ns = 0;
  std::int64_t network_ns = 0;
  std::int64_t fit_ns = 0;
  /// From `Push` to the frame's return, the other stages included.
  std::int64_t total_ns = 0;
  /// The fit of a hand given as keypoints or vertices into parameters (0 for other frames).
  std::int64_t observation_ns = 0;
};

struct RefinedFrame {
  std::string stream;
  std::uint64_t seq = 0;
  std::int64_t t_ns = 0;
  /// The corrected hand, in the tracker's world frame and the tracker's side.
  HandParams hand;
  /// Its 21 keypoints (MANO's order, world frame, metres) when the frame came as keypoints;
  /// `keypoint_order` is the frame's own, for the answer.
  std::optional<Keypoints> keypoints;
  KeypointOrder keypoint_order = KeypointOrder::kMano;
  /// Its vertices (world frame, metres) when the frame came as vertices or asked for them.
  std::optional<Points3f> vertices;
  FrameStatus status = FrameStatus::kPassthrough;
  /// Object points in contact in the denoised field (`c ≥ threshold` and `|d| ≤ 2 mm`).
  int contact_points = 0;
  /// Per finger (thumb, index, middle, ring, pinky): whether any contact point corresponds to it.
  std::array<bool, 5> finger_contact{};
  StageTimes times;
  /// Levenberg–Marquardt iterations of the fit (0 when none ran).
  int fit_iterations = 0;
  /// How the fit ended; empty when none ran (`kPassthrough`). A `kDegraded` frame says why here.
  std::optional<FitStatus> fit_status;
  /// Whether the fit's CPU-time guard, not its work budget, ended it (`FitResult`): the one
  /// outcome that depends on the host's load.
  bool fit_cpu_time_ran_out = false;
  /// The denoised field's share `w` in the field the fit followed (field_fusion.h): 0 without
  /// a denoiser or, with fusion, for a hand away from the object (Refiner); 1 without fusion.
  double network_share = 0.0;
  /// The factor the bound scaled the correction by (correction_bound.h): 1 when it did not bind
  /// or no fit ran, in (0, 1) when the refined hand was moved back toward the tracked one.
  double correction_scale = 1.0;
  /// The correspondence gate the fit ran with, metres (correspondence_gate.h; the fitter's fixed
  /// gate before the stream's noise is known, or with `gate` off); 0 when no fit ran.
  double correspondence_gate_m = 0.0;
  /// Why a `kPassthrough` frame was not corrected.
  PassthroughReason passthrough_reason = PassthroughReason::kNone;
};

/// The frame's status name, with the fit's reason for a degraded frame:
/// "degraded (budget_exhausted)" or "degraded (diverged)".
std::string StatusLabel(const RefinedFrame& frame);

/// The objects that streams may refer to, by id: each mesh in its own frame, its samples and its
/// ray scenes. Shared between the refiners of many streams. Thread-safe: one thread may register
/// while others look up; an entry, once found, stays valid for as long as its holder keeps it,
/// even after its id is registered again.
class ObjectLibrary {
 public:
  struct Entry {
    /// The mesh as registered, after `PrepareObjectMesh`.
    Mesh mesh;
    SurfaceSamples samples;
    /// The ray scenes of `mesh` as a frame sees it (`ObjectFrame`): as registered, and mirrored
    /// for a left hand. Built at registration, they are shared read-only by every stream's
    /// refiner: a new stream does not wait for a BVH (40 ms for 100k triangles).
    std::shared_ptr<const RayScene> scene;
    std::shared_ptr<const RayScene> mirrored_scene;

    const std::shared_ptr<const RayScene>& Scene(bool mirrored) const {
      return mirrored ? mirrored_scene : scene;
    }
  };

  /// The scenes are built on `device`. Precondition: it outlives the library.
  explicit ObjectLibrary(const RayDevice& device) : device_(&device) {}

  /// Registers (or replaces) `id`. The mesh is repaired first (`PrepareObjectMesh`: consistent
  /// outward winding, small holes closed, duplicated faces removed; logged), then `num_points`
  /// area-uniform samples are drawn with `seed` and its two scenes built, outside the library's
  /// lock. Throws `std::invalid_argument` for a mesh that has no area or encloses no volume.
  void Add(const std::string& id, const Mesh& mesh, int num_points, std::uint64_t seed);
  /// The entry of `id`, or null. A refiner that holds an entry sees a re-registration as a
  /// change of object: the pointer differs.
  std::shared_ptr<const Entry> Find(const std::string& id) const;
  /// Registered ids.
  std::size_t size() const;

 private:
  const RayDevice* device_;
  mutable std::mutex mutex_;
  std::map<std::string, std::shared_ptr<const Entry>> entries_;
};

struct RefinerOptions {
  /// Frames kept in the causal window.
  int window = 30;
  /// Frames that go out as `kPassthrough` after a reset while the denoiser's state fills. Two:
  /// the fit's smoothness and acceleration terms need two previous frames.
  int warmup_frames = 2;
  /// Frames of lookahead `L`; 0 is strictly causal. `L > 0` needs `offline_weights`.
  int lookahead = 0;
  /// A frame later than this after the previous one resets the window, nanoseconds.
  std::int64_t max_gap_ns = 200'000'000;
  /// Threshold on the denoised correspondence probability for contact reporting.
  double contact_threshold = 0.5;
  /// `|d|` at most this is contact, metres (TOCH's 2 mm).
  double contact_distance_m = 0.002;
  /// Whether the field is denoised. false: the fit takes the observed field itself (that of the
  /// smoothed tracked hand, `DenoisedField::FromField`), with no network and no weights: the
  /// refiner without its learned prior (`toch eval`'s `fit_only`). Needs `lookahead` 0.
  bool denoise = true;
  /// The streaming denoiser's weights.
  std::filesystem::path streaming_weights;
  /// The offline denoiser's weights, for `lookahead > 0`.
  std::filesystem::path offline_weights;
  FieldOptions field;
  DenoiserOptions denoiser;
  FitterOptions fitter;
  /// The fit of frames that give keypoints or vertices (hand_observation_fitter.h).
  KeypointFitterOptions observation;
  /// Smooth the tracked hand in the object's frame before the field (see above). On by default:
  /// on test B (with the earlier, trace-less models) it lowered the MPJPE from 21.3 to 18.2 mm and
  /// the acceleration error from 36.8 to 9.9 mm/frame² against off (configs/eval.yaml).
  bool smooth = true;
  /// The smoothing filter's settings: cut-offs that adapt to the stream's jitter, at `toch
  /// eval`'s `one_euro_adaptive` choice on val (configs/live.yaml).
  OneEuroOptions smoothing{8.0, 0.1, 1.0, 4.0, OneEuroOptions::NoiseAdaptation{}};
  /// The smoothing of a hand with no object, in the world frame (with `smooth`). It follows a
  /// moving hand closely (high cut-offs and `beta`, adapting up to 64 Hz): on the four real Leap
  /// Motion recordings of tests/data/leap it stays within 0.8 mm of the unsmoothed hand at p99,
  /// with no lag (configs/live.yaml).
  OneEuroOptions free_hand_smoothing = [] {
    OneEuroOptions o{16.0, 1000.0, 1.0, 8.0, OneEuroOptions::NoiseAdaptation{}};
    o.adaptation->highest_cutoff_hz = 64.0;
    return o;
  }();
  /// While the hand is in contact (the previous frame's denoised field had `contact_points`, and
  /// its tracked hand was near the object: see the file comment), the smoothing's cut-offs at rest
  /// are multiplied by this (0 < scale <= 1; 1: the same in and
  /// out of contact). A held hand stands still in the object's frame, so there the tracker's
  /// motion is mostly its noise; on the approach and the release the hand moves, and the
  /// filter follows it at its own cut-offs. Chosen on val (configs/eval.yaml).
  double contact_cutoff_scale = 0.5;
  /// The blend of the observed and denoised fields by the stream's noise (with `denoise`).
  FieldFusionOptions fusion;
  /// The bound on how far a refined hand may lie from the tracked one.
  CorrectionBoundOptions bound;
  /// The fit's correspondence gate, set by the stream's noise (σ_s as `bound` takes it).
  CorrespondenceGateOptions gate;

  /// Names the field, its value and the rule broken; includes the nested options.
  Status Validate() const;
};

/// The denoisers' weights of a refiner, loaded once and shared by the refiners of every stream
/// (denoiser.h). Null where the options need none.
struct RefinerModels {
  std::shared_ptr<const DenoiserWeights> streaming;
  std::shared_ptr<const DenoiserWeights> offline;

  /// Loads what `options` need: the streaming weights when `denoise` and `lookahead == 0`, the
  /// offline weights when `denoise` and `lookahead > 0`. Throws as `DenoiserWeights::Load`.
  static RefinerModels Load(const RefinerOptions& options);
};

class Refiner {
 public:
  /// Loads the denoiser(s). Hands of each side are posed with `hands.For(side)`; when that model
  /// is not the one the weights were trained on, its `y` reaches the network through a
  /// `TemplateMap` (network_hand.h). Throws `std::invalid_argument` for invalid options or weights
  /// trained on another hand model, and `std::runtime_error` for missing weights. Precondition:
  /// `device` and `objects` outlive the refiner.
  Refiner(const HandSet& hands, const RayDevice& device, const ObjectLibrary& objects,
          const RefinerOptions& options);
  /// The same with weights loaded once (`RefinerModels::Load(options)`): no load time per stream.
  /// Throws `std::invalid_argument` also when `models` lacks the weights `options` need.
  Refiner(const HandSet& hands, const RayDevice& device, const ObjectLibrary& objects,
          const RefinerOptions& options, const RefinerModels& models);
  ~Refiner();

  /// Takes the next tracked frame and returns the frames that are ready: exactly one when
  /// `lookahead = 0`, none while the lookahead fills. A frame without a known object comes back
  /// at once, passed through (see above), after the frames still held for lookahead.
  std::vector<RefinedFrame> Push(const StreamFrame& frame);
  /// Releases the frames still held for lookahead (at the end of a stream).
  std::vector<RefinedFrame> Flush();

  /// Frames since the last reset.
  int frames_in_window() const { return static_cast<int>(window_.size()); }
  /// Resets so far (gaps, object or side changes).
  int num_resets() const { return num_resets_; }

 private:
  /// One frame in the window.
  struct Slot {
    StreamFrame frame;
    std::chrono::steady_clock::time_point arrival;
    /// The object's frame, mirrored for a left hand.
    ObjectFrame object_frame;
    /// The tracker's hand in the object's frame, as a right hand (smoothed with `smooth`).
    HandParams observed;
    /// The same before the smoothing: what the correction is measured from.
    HandParams tracked;
    TochField noisy;
    /// `noisy` on the hand's own template, where the network's is another and `fuses()` (else
    /// empty).
    TochField own_template;
    /// Whether the tracked hand is near the object (see the file comment).
    bool near_object = true;
    /// The denoised field's share in the field the fit follows (field_fusion.h); 1 until the
    /// jitter can be estimated, and without fusion; 0 with fusion away from the object.
    double network_share = 1.0;
    /// The correction allowed (correction_bound.h), metres; `D₀` until the noise can be
    /// estimated.
    double allowed_correction_m = 0.0;
    /// The fit's correspondence gate (correspondence_gate.h), metres; the fitter's own until the
    /// noise can be estimated, and with the gate's adaptation off.
    double gate_m = 0.0;
    /// Frames since the last reset, this one included.
    int index_since_reset = 0;
    StageTimes times;
    /// What went out, in the object's frame, as a right hand.
    std::optional<HandParams> output;
  };
  struct ObjectState;
  struct HandState;

  /// The model, fitter and template map of `side`, built on first use.
  HandState& HandFor(Side side);

  void Reset();
  /// Whether the fit follows the fusion of the observed and denoised fields.
  bool fuses() const { return options_.denoise && options_.fusion.enabled; }
  /// A frame with no known object: smoothed in the world frame, `kPassthrough`.
  std::vector<RefinedFrame> PassThrough(const StreamFrame& frame,
                                        std::chrono::steady_clock::time_point arrival,
                                        std::int64_t observation_ns, PassthroughReason reason);
  /// The keypoints and vertices of `out.hand` that `frame` asked for.
  void AddPoints(const StreamFrame& frame, RefinedFrame& out) const;
  RefinedFrame Finish(Slot& slot, const DenoisedField& denoised);
  void Step(Slot slot);

  HandSet hands_;
  const RayDevice& device_;
  const ObjectLibrary& objects_;
  RefinerOptions options_;
  std::unique_ptr<StreamingDenoiser> streaming_;
  std::unique_ptr<OfflineDenoiser> offline_;
  HandOneEuroFilter smoother_;
  HandOneEuroFilter free_smoother_;
  /// The jitter of the unsmoothed hand in the object's frame, fed only when `fuses()`.
  JitterEstimator jitter_;
  HandObservationFitter observation_fitter_;
  std::unique_ptr<HandState> hand_state_[2];
  HandState* hand_ = nullptr;

  std::unique_ptr<ObjectState> object_;
  ObjectGeometry object_geometry_;
  std::deque<Slot> window_;
  std::vector<RefinedFrame> ready_;
  std::optional<std::int64_t> last_t_ns_;
  int num_resets_ = 0;
  /// `RefinedFrame::contact_points` of the frame that went out last (0 after a reset).
  int last_contact_points_ = 0;
};

}  // namespace toch::filter
