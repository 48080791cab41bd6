#pragma once

/// TOCH's offline refinement of a whole recorded sequence, as the paper does it (Zhou et al.,
/// ECCV 2022, Sections 3.2–3.3), and grasp transfer between objects (Section 4.5).
///
///   every frame: tracked hand (world) ─► [first pass: the causal refiner, refiner.h]
///       ─► object's frame ─► TOCH field
///   windows of `window` frames every `stride` ─► bidirectional denoiser ─► blended per frame
///       (or, with `denoise` false, the field itself)
///   all frames at once ─► batch fit (Ceres, `SequenceFitter`) ─► back to the world frame
///
/// **First pass** (`OfflineOptions::first_pass`, what `toch refine-offline` ships). The paper
/// refines the tracker's frames. With a first pass, the causal refiner of `toch refine`
/// (refiner.h: smoothing in the object's frame, the streaming denoiser fused by the stream's
/// noise, the warm-started fit) runs over the sequence first, and the offline stages refine its
/// output: the batch fit starts from and is pulled toward the first pass's hands, and sees the
/// whole sequence, so its smoothness and acceleration terms use the frames after each frame too.
/// With `denoise` false the fit follows the field of the first pass's hands (their contacts,
/// which the streaming denoiser already corrected) instead of the bidirectional denoiser's,
/// which on the val split bent the first pass's good fingers (docs/EVAL.md). The first pass
/// needs each frame's capture time (`TrackedFrame::t_ns`, increasing).
///
/// **Windows.** The denoiser sees `window` frames at a time (the authors train on 30), starting
/// every `stride` frames (the authors' 15); the last window ends at the last frame, and a sequence
/// shorter than `window` is one window (`SlidingWindows`). A frame covered by several windows takes
/// its field from one of them or from their mean (`WindowBlend`).
///
/// **Batch fit.** One least-squares problem over every frame's parameters (Eq. 6–8):
///
///   E = Σ_i w_c Σ_j ‖Σ_l b_jl p_{v_jl}(θ^i, β) + t^i − (o_j + d̂_j^i n_j)‖²    correspondence (7)
///     + Σ_i w_pθ ‖θ^i − θ̃^i‖² + w_pt ‖t^i − t̃^i‖²                         tracker prior
///     + w_s Σ_{i≥1} ‖θ^i − θ^{i−1}‖²                                         pose smoothness (w₃)
///     + w_a Σ_{i≥2} Σ_k ‖p_k^i − 2 p_k^{i−1} + p_k^{i−2}‖²                     joint accel. (w₄)
///     + w_β ‖β‖² + w_θ Σ_i ‖θ^i_fingers‖²                                   regularisers (w₁, w₂)
///     + w_pβ ‖β − β̃‖²                                                          tracker's shape
///     + w_pen Σ_i Σ_{v inside O} δ(p_v^i + t^i)²                               penetration (opt.)
///
/// with `θ̃^i, t̃^i` the tracker's frame `i` in the object's frame, `p_k^i` the 21 keypoints of frame
/// `i` (metres, so the acceleration is in m/frame²), and the symbols of fitter.h. **One shape `β`
/// is shared by all frames**, as in the paper's Eq. 6 (the hand does not change shape during a
/// sequence): it is one Ceres parameter block that every frame's residuals read, and `w_β ‖β‖²` is
/// counted once. Weights default to the authors' 20 / 0.05 / 1.0 / 1e-3 / 1e-4. Differences from
/// the authors' code: Levenberg–Marquardt on a sparse normal-equation solver instead of Adam steps,
/// the acceleration squared (least squares), a weak prior toward the tracker (it holds the joints
/// that no correspondence constrains, as the streaming fitter's does) and the penetration term,
/// off by default (the authors have none). Stage 1 fits the wrist orientations and translations
/// only, stage 2 everything.
///
/// **Windowed fit.** With `SequenceFitOptions::window > 0` the problem is solved in overlapping
/// windows instead, in order: the frames a window shares with the windows before it are held
/// fixed (their parameters and shape as those windows left them) and enter only through the
/// smoothness and acceleration terms that join them to the new frames, so the result is
/// continuous across windows. Each window fits its own `β`. `window = 0` (the default) is the one
/// joint problem, which is sparse (each frame touches its neighbours and the shared `β`) and
/// solves a few hundred frames in about a second.
///
/// **Left hands.** As the refiner (refiner.h): a left-hand sequence is mirrored `x → −x` with its
/// object and the object's poses, processed as a right hand, and mirrored back. A sequence must
/// keep one side throughout.
///
/// Units: metres, radians; times in nanoseconds.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "toch/core/field.h"
#include "toch/core/hand_model.h"
#include "toch/core/hand_set.h"
#include "toch/core/raycast.h"
#include "toch/core/sampling.h"
#include "toch/core/status.h"
#include "toch/filter/denoiser.h"
#include "toch/filter/field_dataset.h"
#include "toch/filter/fitter.h"
#include "toch/filter/refiner.h"

namespace toch::filter {

/// A run of consecutive frames `[start, start + size)`.
struct FrameRange {
  int start = 0;
  int size = 0;

  int end() const { return start + size; }
  bool operator==(const FrameRange& other) const {
    return start == other.start && size == other.size;
  }
};

/// Windows of `window` frames starting every `stride` frames over `num_frames` frames: starts
/// `0, stride, 2·stride, …` while the window fits, then one more window ending at the last frame
/// when the last start left frames uncovered. One window of all frames when `num_frames <=
/// window`; none for no frames. Precondition: `window >= 1`, `1 <= stride <= window`.
std::vector<FrameRange> SlidingWindows(int num_frames, int window, int stride);

/// How the outputs of overlapping denoiser windows are merged into one field per frame.
enum class WindowBlend {
  /// Each frame takes the window in which it is most central (the largest distance to the
  /// window's nearer end; the earlier window on a tie): every frame is denoised with the most
  /// context on both sides, and its field is one network output, not a mixture.
  kMostCentral,
  /// The mean over the windows that cover the frame: `c_prob` is averaged; `d` and `y` are
  /// averaged with weights `c_prob` (a window that did not query a point, `c_prob = 0`, does not
  /// pull its `d` and `y` toward zero). `queried` is the union.
  kAverage,
};

/// "most_central" or "average".
std::string_view WindowBlendName(WindowBlend blend);
/// Parses the names above; anything else is `std::nullopt`.
std::optional<WindowBlend> ParseWindowBlend(std::string_view name);

/// One field per frame from the denoised windows: `outputs[w]` holds window `windows[w]`'s frames
/// in order. Precondition: the windows cover `[0, num_frames)`, each output has its window's size
/// and all fields the same point count.
std::vector<DenoisedField> BlendWindows(const std::vector<FrameRange>& windows,
                                        const std::vector<std::vector<DenoisedField>>& outputs,
                                        int num_frames, WindowBlend blend);

struct SequenceFitOptions {
  /// Object points whose predicted correspondence probability is at least this are fitted.
  double contact_threshold = 0.5;
  /// Per frame, at most this many are fitted (an even stride through the points; `w_c` scaled by
  /// `contacts / max_correspondences`, as `FitterOptions::max_correspondences`).
  int max_correspondences = 400;

  /// `w_c`, per m² and point (the authors' 20).
  double correspondence_weight = 20.0;
  /// `w_pθ`, the prior toward the tracker's pose, per rad² of each of the 48 pose values.
  double prior_pose_weight = 1e-2;
  /// `w_pt`, the prior toward the tracker's translation, per m².
  double prior_trans_weight = 1.0;
  /// `w_s`, pose smoothness between consecutive frames, per rad² of the 48 pose values (the
  /// authors' 0.05).
  double smoothness_weight = 0.05;
  /// `w_a`, acceleration of the 21 keypoints over consecutive triples, per (m/frame²)² (the
  /// authors' 1.0).
  double acceleration_weight = 1.0;
  /// `w_β`, per unit² of the shared shape (the authors' 1e-3).
  double shape_weight = 1e-3;
  /// `w_pβ`, the prior toward the tracker's mean shape `β̃` (the mean of the observed frames'
  /// `β`), per unit², as `FitterOptions::prior_shape_weight`. 0 (the authors') leaves the shape
  /// pulled toward the mean hand only, and the fit may then use `β` to meet the correspondences of
  /// a few frames, moving every frame's joints.
  double prior_shape_weight = 0.0;
  /// `w_θ`, per rad² of the 45 finger values of each frame (the authors' 1e-4).
  double pose_norm_weight = 1e-4;
  /// Whether the shared `β` is fitted in stage 2; if not it stays at the tracker's mean shape.
  bool optimize_shape = true;
  /// `w_pen`, per m² of depth and penetrating vertex; 0 (the authors') disables the term.
  double penetration_weight = 0.0;
  /// Hand vertices within this distance of the object at the tracker's pose (or inside it) are
  /// each frame's penetration candidates, metres.
  double penetration_margin_m = 0.005;

  /// Frames per fitting window; 0 fits all frames as one joint problem (see the file comment).
  int window = 0;
  /// Frames between the starts of fitting windows, `1 <= stride <= window` (unused when `window`
  /// is 0). With the authors' 30 / 15, each window after the first fits 15 new frames against 15
  /// fixed ones.
  int stride = 15;

  /// Levenberg–Marquardt iterations of stage 1 (wrist orientations and translations).
  int rigid_max_iterations = 20;
  /// Levenberg–Marquardt iterations of stage 2 (everything).
  int full_max_iterations = 50;
  /// Ceres' relative cost decrease below which a stage has converged.
  double function_tolerance = 1e-6;
  /// Ceres' relative step size below which a stage has converged.
  double parameter_tolerance = 1e-8;
  /// Ceres' threads for the Jacobian and the linear solve.
  int num_threads = 1;
  /// A fitted frame whose 21 keypoints lie farther than this from the tracker's, on average
  /// (MPJPE), is replaced by the tracker's frame, metres: the online fitter's guard
  /// (`FitterOptions::max_deviation_m`), per frame. Zero disables the guard.
  double max_deviation_m = 0.05;

  /// Weights finite and >= 0 (`correspondence_weight` > 0), the threshold in [0, 1], counts
  /// positive, `window >= 0` and `1 <= stride <= window` when `window > 0`, `max_deviation_m`
  /// finite and >= 0.
  Status Validate() const;
};

struct SequenceFitResult {
  /// The fitted right hands in the object's frame, one per frame; the tracker's frames when the
  /// fit is not `usable`.
  std::vector<HandParams> params;
  /// False when a solve failed or gave non-finite parameters.
  bool usable = false;
  /// Levenberg–Marquardt iterations over every window and stage.
  int iterations = 0;
  /// Problems solved: 1 for the joint fit, else the number of windows.
  int num_problems = 0;
  /// Object points fitted, summed over the frames.
  int num_correspondences = 0;
  /// Frames replaced by the tracker's because the fit strayed past `max_deviation_m`.
  int num_rejected = 0;
  /// `E` (the sum of weighted squares above, fixed frames' own terms excluded) before and after,
  /// summed over the problems.
  double initial_cost = 0.0;
  double final_cost = 0.0;
  /// Wall-clock time of `Fit`, nanoseconds.
  std::int64_t time_ns = 0;
  /// Ceres' reason for stopping the last stage, or why the fit is not usable.
  std::string message;
};

/// The batch fit of a whole sequence (see the file comment). Immutable after construction.
class SequenceFitter {
 public:
  /// Builds the canonical template's ray scene (for `Proj_Y`). Throws `std::invalid_argument` for
  /// invalid options. Precondition: `model` and `device` outlive the fitter.
  SequenceFitter(const HandModel& model, const RayDevice& device,
                 const SequenceFitOptions& options = {});

  /// Fits frame `i` to `fields[i]`, starting from and pulled toward `observed[i]` (right hands,
  /// object's frame). `object` is the object's closed mesh in that frame, for the penetration
  /// term; null skips it. Throws `std::invalid_argument` for sequences of different lengths, a
  /// hand that is not right or a field whose arrays differ in size. `progress`, when set, is
  /// called after each problem with the problems done and their total.
  SequenceFitResult Fit(const std::vector<PredictedField>& fields,
                        const std::vector<HandParams>& observed, const RayScene* object = nullptr,
                        const std::function<void(int done, int total)>& progress = {}) const;

  const SequenceFitOptions& options() const { return options_; }

 private:
  SequenceFitOptions options_;
  SkinningModel skinning_;
  RayScene template_scene_;
};

/// The causal refiner that runs before the offline stages (see the file comment).
struct FirstPassOptions {
  /// Its settings, those of `toch refine` (configs/live.yaml). `lookahead` must be 0.
  RefinerOptions refiner;
  /// The object samples its fields are computed at, drawn with `sample_seed`.
  int num_points = 2000;
  std::uint64_t sample_seed = 0;

  /// `refiner` valid with `lookahead` 0, `num_points > 0`.
  Status Validate() const;
};

struct OfflineOptions {
  /// The denoiser's weights: an offline (bidirectional) model, or a streaming one unrolled over
  /// each window. Loaded even when `denoise` is false: `Transfer` always denoises.
  std::filesystem::path weights = "models/offline/weights.pt";
  /// The causal refiner run over the sequence first; none: the offline stages refine the
  /// tracker's frames, as the paper does.
  std::optional<FirstPassOptions> first_pass;
  /// Whether `Run` denoises the fields with the bidirectional denoiser; false: the batch fit
  /// follows the field of the hands it refines (with `first_pass`, the first pass's). `Transfer`
  /// always denoises.
  bool denoise = true;
  /// Frames per denoiser window (the authors' 30).
  int window = 30;
  /// Frames between the starts of denoiser windows (the authors' 15), `1 <= stride <= window`.
  int stride = 15;
  /// How overlapping windows are merged.
  WindowBlend blend = WindowBlend::kMostCentral;
  FieldOptions field;
  DenoiserOptions denoiser;
  SequenceFitOptions fit;

  /// `weights` non-empty, `window >= 1`, `1 <= stride <= window`, and the nested options.
  Status Validate() const;
};

/// Wall-clock time of each stage of a run, nanoseconds.
struct OfflineTimes {
  /// The causal refiner's first pass (0 without one).
  std::int64_t first_pass_ns = 0;
  std::int64_t field_ns = 0;
  std::int64_t network_ns = 0;
  std::int64_t fit_ns = 0;
  std::int64_t total_ns = 0;
};

struct OfflineResult {
  /// The refined hands in the world frame and the tracker's side, one per input frame; the
  /// tracker's own frames (with a first pass, the first pass's) when `fit.usable` is false.
  std::vector<HandParams> hands;
  /// The first pass's hands (world frame, the tracker's side), the ones the offline stages
  /// refined; empty without a first pass.
  std::vector<HandParams> first_pass;
  /// The field each frame was fitted to, at the object's samples (for a left hand, at the
  /// mirrored samples, in the same order): the blended denoised field, or with `denoise` false
  /// the refined hands' own.
  std::vector<DenoisedField> denoised;
  /// The denoiser's windows; none when `denoise` is false.
  std::vector<FrameRange> windows;
  /// The batch fit (its `params` in the object's frame, right hands).
  SequenceFitResult fit;
  OfflineTimes times;
};

/// The stages `OfflineProgress` reports, in order.
enum class OfflineStage { kFirstPass, kField, kNetwork, kFit };

/// Called after each unit of work of a stage (a frame's field, a denoiser window, a fitting
/// problem) with the units done and the stage's total.
using OfflineProgress = std::function<void(OfflineStage stage, int done, int total)>;

/// A grasp transferred to another object (paper §4.5).
struct TransferResult {
  /// The fitted hands in the world frame and the source's side, one per source frame, against the
  /// target object placed at the source object's pose of each frame; the source's hands when
  /// `fit.usable` is false.
  std::vector<HandParams> hands;
  /// The decoded field of each frame at the target's samples (the fit's input).
  std::vector<DenoisedField> decoded;
  /// The fitted hand's own (exact) field of each frame at the target's samples.
  std::vector<TochField> fitted;
  std::vector<FrameRange> windows;
  SequenceFitResult fit;
  OfflineTimes times;
};

/// The offline pipeline, its denoiser loaded once for many sequences. Not thread-safe (the
/// denoiser is not).
class OfflineRefiner {
 public:
  /// Loads the denoiser. A sequence of each side is posed with `hands.For(side)`, its `y` carried
  /// onto the network's template and back when the weights were trained on another hand model
  /// (network_hand.h). Throws `std::invalid_argument` for invalid options or weights trained on
  /// another hand model, and `std::runtime_error` for missing or malformed weights. Precondition:
  /// `device` outlives the refiner.
  OfflineRefiner(const HandSet& hands, const RayDevice& device, const OfflineOptions& options);
  ~OfflineRefiner();

  /// Refines `frames` (world frame, one side) of one object: `object` is its mesh in its own
  /// frame, as `PrepareObjectMesh` (mesh_repair.h) leaves it, and `samples` the points its fields
  /// are computed at. Throws `std::invalid_argument` for no frames, a change of side, a mesh
  /// that encloses no volume or still needs a repair, or, with a first pass, capture times that
  /// do not increase.
  OfflineResult Run(const Mesh& object, const SurfaceSamples& samples,
                    const std::vector<TrackedFrame>& frames, const OfflineProgress& progress = {});

  /// Transfers the grasp sequence `frames` of `source` (its mesh and samples) to `target`: the
  /// source's fields are encoded at the source's points, decoded at the target's (the decoder reads
  /// the latent of each frame next to each query point's geometry), and the hand is fitted to the
  /// target's decoded fields, starting from and pulled toward the source's hands. Both meshes are
  /// in their own frames, which are identified: the target takes the source's place. Throws as
  /// `Run`.
  TransferResult Transfer(const Mesh& source, const SurfaceSamples& source_samples,
                          const std::vector<TrackedFrame>& frames, const Mesh& target,
                          const SurfaceSamples& target_samples,
                          const OfflineProgress& progress = {});

  const OfflineOptions& options() const { return options_; }

 private:
  struct HandState;
  /// The model, fitter and template map of `side`, built on first use.
  HandState& HandFor(Side side);

  /// The causal refiner over `frames`: its hands, one per frame (world frame).
  std::vector<HandParams> FirstPass(const Mesh& object, const std::vector<TrackedFrame>& frames,
                                    const OfflineProgress& progress);

  HandSet hands_;
  const RayDevice& device_;
  OfflineOptions options_;
  OfflineDenoiser denoiser_;
  std::unique_ptr<HandState> hand_state_[2];
  /// The first pass's object, registered afresh for each `Run`, and its weights, loaded once.
  ObjectLibrary first_pass_objects_;
  RefinerModels first_pass_models_;
};

/// `OfflineRefiner(hands, device, options).Run(object, samples, frames, progress)`.
OfflineResult RefineOffline(const HandSet& hands, const RayDevice& device, const Mesh& object,
                            const SurfaceSamples& samples, const std::vector<TrackedFrame>& frames,
                            const OfflineOptions& options, const OfflineProgress& progress = {});

/// `OfflineRefiner(hands, device, options).Transfer(...)`.
TransferResult TransferGrasp(const HandSet& hands, const RayDevice& device, const Mesh& source,
                             const SurfaceSamples& source_samples,
                             const std::vector<TrackedFrame>& frames, const Mesh& target,
                             const SurfaceSamples& target_samples, const OfflineOptions& options,
                             const OfflineProgress& progress = {});

}  // namespace toch::filter
