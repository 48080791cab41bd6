#pragma once

/// The warm-started, CPU-time-budgeted fit of the hand to one frame's denoised TOCH field (Zhou et
/// al., ECCV 2022, Section 3.3), for a live stream.
///
/// **Energy.** For the object points `o_j` (normals `n_j`) whose predicted correspondence
/// probability passes `contact_threshold`, the target is `ŷ_obj,j = o_j + d̂_j n_j` (Eq. 5), and
/// the hand point is `Proj_Y(ŷ_j)`: the closest point of the canonical template to the predicted
/// `ŷ_j`, as a triangle and barycentric coordinates `b_j`, skinned with the current parameters.
/// The fit minimises, in the object's frame,
///
///   E(θ, β, t) = w_c Σ_j ω_j ‖Σ_i b_ji p_{v_ji}(θ, β) + t − ŷ_obj,j‖²       correspondence (7)
///              + w_pθ ‖θ − θ̃‖² + w_pt ‖t − t̃‖²                          tracker prior
///              + w_s ‖θ − θ^{t−1}‖²                                     pose smoothness (8, w₃)
///              + w_a Σ_k ‖p_k − 2 p_k^{t−1} + p_k^{t−2}‖²                 joint acceleration (8,
///              w₄)
///              + w_β ‖β‖² + w_θ ‖θ_fingers‖²                             regularisers (8, w₁, w₂)
///              + w_pen Σ_{v inside O} δ(p_v + t)²                          penetration
///
/// with `θ̃, t̃` the tracker's observation, `θ^{t−1}` and `p^{t−1}, p^{t−2}` (21 keypoints) the
/// previous refined frames, and `δ` a vertex's depth inside the object (`PenetrationTracker` in
/// hand_cost.h: the distance to the closest surface point, linearised afresh at every solver
/// evaluation). Differences from the paper: the authors fit offline windows with Adam and no
/// penetration term; here one frame is fitted by Levenberg–Marquardt against the previous refined
/// frames (causal), the acceleration is squared (least squares), `w_θ` applies to the 45 finger
/// values only (the wrist orientation is absolute, so pulling it toward zero would be a bias),
/// the prior keeps the parts without correspondences at the tracker's pose, and each
/// correspondence weighs `ω_j = 1 / (1 + |d̂_j| / s)` (`correspondence_falloff_m`; the authors'
/// weigh all alike).
///
/// **Stages.** As the paper: first the wrist orientation and translation only, then everything.
/// The solve starts from the previous refined frame when there is one (warm start), else from
/// the observation; a warm start skips the first stage unless `rigid_stage_when_warm`.
///
/// **Outcome.** `FitResult::status` says how far to trust the result: `kConverged` is the fit;
/// `kBudgetExhausted` is the solver's best point when the budget ran out, which passed the same
/// checks as a converged fit (finite, no higher energy than the warm start, within
/// `max_deviation_m` of the observation); on `kDiverged` the caller passes the tracker's frame
/// through.
///
/// **Left hands.** The fitter works on right hands only. For a left hand, the caller mirrors the
/// whole frame in `x → −x` first: the object points and normals (negate x), the object's mesh
/// for the penetration scene (negate x and reverse the winding, as `HandModel::Template` does),
/// `ŷ` when it was expressed on the left template, and every `HandParams` (`Mirrored`); then it
/// mirrors `FitResult::params` back with `Mirrored`. A field computed in the mirrored frame
/// against the right template needs no change to `ŷ`.
///
/// Units: metres, radians; times in nanoseconds.

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "toch/core/hand_model.h"
#include "toch/core/raycast.h"
#include "toch/core/status.h"
#include "toch/filter/hand_cost.h"

namespace toch {

/// One frame's denoised TOCH field at the object's sample points, in the object's frame.
struct PredictedField {
  /// `N x 3` object points `o`, metres.
  Points3f points;
  /// `N x 3` unit outward normals `n`.
  Points3f normals;
  /// `N` predicted correspondence probabilities `c ∈ [0, 1]` (the network's sigmoid; 0 or 1 for
  /// an exact field).
  Eigen::VectorXf contact_probability;
  /// `N` signed distances `d̂` along the normal, metres.
  Eigen::VectorXf distance;
  /// `N x 3` predicted corresponding points `ŷ` on the canonical right template, metres.
  Points3f hand_points;

  int size() const { return static_cast<int>(points.rows()); }
};

/// One fitted object point: `Proj_Y(ŷ)` as a template triangle and barycentric coordinates, and
/// its target `o + d̂ n`.
struct Correspondence {
  std::array<int, 3> vertices;
  Vec3d barycentric;
  Vec3d target;
  /// `ω = 1 / (1 + |d̂| / s)`, the falloff's weight relative to `w_c` (1 without a falloff).
  double weight = 1.0;
};

/// The fitted object points of `field`: those whose probability is at least `contact_threshold`
/// (with finite values), evenly thinned to at most `max_correspondences` (scaling `*weight` by
/// `total / kept` to keep the term's balance), each with `Proj_Y(ŷ)` on the template (the closest
/// point of `template_scene`, whose triangles are `faces`), its target `o + d̂ n`, and its weight
/// `1 / (1 + |d̂| / falloff_m)` (1 when `falloff_m` is 0).
std::vector<Correspondence> SelectCorrespondences(const PredictedField& field,
                                                  double contact_threshold, int max_correspondences,
                                                  const RayScene& template_scene,
                                                  const Faces& faces, double* weight,
                                                  double falloff_m = 0.0);

/// The correspondences whose target lies within `gate_m` of their hand point on `observed_vertices`
/// (the tracker's hand, posed): a target farther from the tracker than its noise can explain is
/// the denoiser's memory of a contact the hand has left, and would pull the fit after it.
std::vector<Correspondence> GateByObservation(const std::vector<Correspondence>& correspondences,
                                              const Points3f& observed_vertices, double gate_m);

/// The refined frames before this one, right hands, or nothing at the start of a stream.
struct FitHistory {
  /// Frame `t − 1`: the warm start and the pose smoothness.
  std::optional<HandParams> previous;
  /// Frame `t − 2`: with `previous`, the joint acceleration.
  std::optional<HandParams> before_previous;
};

struct FitterOptions {
  /// Object points whose predicted correspondence probability is at least this are fitted. Below
  /// the authors' 0.5: with the streaming model, 0.3 lowered the MPJPE and raised the C-IoU of
  /// every noise set on val (configs/eval.yaml).
  double contact_threshold = 0.3;
  /// At most this many of them are fitted: beyond it, an even stride through the field's points
  /// (area-uniform samples, so an even stride is a uniform subsample) picks them, and `w_c` is
  /// scaled by `contacts / max_correspondences` to keep the term's weight against the priors. The
  /// solve's cost grows linearly with the count (a `3N x 51` Jacobian). A grasp's field has 200
  /// to 350 of them; 120, evenly spread over the contact patch, constrain the hand's 51 unknowns
  /// as well: against 400, every val set scored within 0.03 mm MPJPE and 0.1 points C-IoU
  /// (configs/eval.yaml), and the fit's p50 / p90 in `toch bench` fell from 2.6 / 4.8 to
  /// 1.8 / 3.3 ms.
  int max_correspondences = 120;

  /// `w_c`, per m² and point (the authors' 20). The defaults of `w_c`, `w_pθ` and `w_a` were
  /// chosen on the val split by a grid (configs/eval.yaml): against a denoised field with errors of
  /// several millimetres, the authors' balance let the correspondences bend the fingers away from
  /// good input.
  double correspondence_weight = 2.0;
  /// `s`, metres: correspondence `j` weighs `ω_j = 1 / (1 + |d̂_j| / s)` times `w_c`; 0 weighs all
  /// alike (the authors'). The points near contact decide contact and are the ones a denoised
  /// field places best; the far ones (up to 10 cm) mostly carry its errors. Chosen on val
  /// (configs/eval.yaml): against 0, 2 mm lowered the MPJPE of every set (val/B 10.4 -> 9.8 mm)
  /// and raised C-IoU on all but R-high (val/B 18.9 -> 20.5 %, R-high 21.5 -> 20.0 %).
  double correspondence_falloff_m = 0.002;
  /// `w_pθ`, the prior toward the tracker's pose, per rad² of each of the 48 pose values (the
  /// authors' 1e-2): strong enough to hold the joints that have no correspondence, and the
  /// fingers against a field's errors, weak enough against `w_pen` to unbend a finger out of the
  /// object. Chosen on val with `w_pen` (configs/eval.yaml): with the shipped model, 0.3 and
  /// `w_pen` 100 held fingers inside the object (val/R-high IV 0.165 cm³); 0.05 and 1000 leave
  /// 0.003 cm³.
  double prior_pose_weight = 0.05;
  /// `w_pt`, the prior toward the tracker's translation, per m².
  double prior_trans_weight = 1.0;
  /// `w_s`, pose smoothness against the previous refined frame, per rad² (the authors' 0.05).
  double smoothness_weight = 0.05;
  /// `w_a`, joint acceleration over the 21 keypoints, per (m/frame²)² (the authors' 1.0, for a
  /// batch fit). Online it pulls toward the extrapolation of the two previous outputs, whose
  /// errors it carries forward: every val set was worse with it (T0.01 MPJPE 9.72 -> 11.5 mm), so
  /// it is off by default.
  double acceleration_weight = 0.0;
  /// The prior toward the tracker's shape `β`, per unit². A hand's shape does not change from
  /// frame to frame; without this pull the fit used `β` as a free knob to meet the penetration
  /// and acceleration terms, and moved the joints by centimetres (tests/refiner_test.cc).
  double prior_shape_weight = 1.0;
  /// `w_β`, per unit² of shape (the authors' 1e-3).
  double shape_weight = 1e-3;
  /// `w_θ`, per rad² of the 45 finger values (the authors' 1e-4).
  double pose_norm_weight = 1e-4;
  /// Whether `β` is fitted in the second stage; if not it stays at the warm start. Off: a hand's
  /// shape does not change from frame to frame and the prior holds it at the tracker's anyway;
  /// fixed, the solve has 51 unknowns instead of 61 (its normal equations cost about a third
  /// less), and every val set scored the same or better (configs/eval.yaml: MPJPE within
  /// 0.1 mm, tracker 14.15 -> 14.05 mm).
  bool optimize_shape = false;

  /// `w_pen`, per m² of depth and penetrating vertex; 0 disables the term. 1500 times the
  /// correspondence weight, so that a penetrating vertex wins over the correspondences and the
  /// prior that hold it. Chosen on val (`toch eval --split val`, 10 sequences a set): against
  /// 1000, the refiner's C-IoU rose on T0.01 (31.2 -> 33.1 %), T0.02 (20.3 -> 21.7 %) and B
  /// (29.0 -> 30.1 %) at an equal or lower MPJPE on every set but tracker (+0.03 mm). 5000 and
  /// 10000 raised the contact further, but the fit without the denoiser then overtook the
  /// refiner on tracker's, and at 10000 some fits ran out of their budget.
  double penetration_weight = 3000.0;
  /// Hand vertices within this distance of the object's surface at the warm start (or inside it)
  /// are the penetration candidates, metres. It bounds how far a vertex can move into the object
  /// during one frame's solve and still be penalised; each candidate adds a row to the solve. At
  /// 5 mm, fingers that the prior pulled deeper escaped the term (val/R-high IV 0.217 cm³); at
  /// 10 mm, 0.082 cm³, for 0.3-0.9 ms more fit at the p90 of `toch bench` (configs/eval.yaml,
  /// README).
  double penetration_margin_m = 0.01;
  /// Outside candidates within this distance of the surface give the solver's model a row
  /// (`NearSurfaceOptions`, hand_cost.h), metres; 0 turns it off. The energy and its minima are
  /// unchanged: the row only shortens the steps that would push a vertex in. Without it a
  /// contact frame spent half of its iterations on steps that pushed a finger into the object
  /// and were rejected: in `toch bench`, the fit's p90 was 16 iterations.
  double near_surface_m = 0.002;
  /// The near-surface row's curvature relative to `w_pen`. Chosen on val with
  /// `near_surface_m` (configs/eval.yaml): 0.01 cut the fit's p90 iterations from 10 to 6 in
  /// `toch bench` with the val scores within 0.1 mm MPJPE and IV lower on five sets; at 0.1 the
  /// rows held vertices that should leave the surface, and fits ran to their cap.
  double near_surface_scale = 0.01;

  /// Levenberg–Marquardt iterations of the rigid stage (wrist orientation and translation).
  int rigid_max_iterations = 10;
  /// Whether the rigid stage also runs when warm-starting from a previous refined frame. The
  /// paper's first stage guards against a far initial estimate; in the object's frame a warm start
  /// is already close (a grasping hand barely moves relative to its object between frames), and
  /// skipping the stage saves one of the two solves.
  bool rigid_stage_when_warm = false;
  /// Levenberg–Marquardt iterations of the full stage. Reaching this cap is `kBudgetExhausted`,
  /// as deterministic as the work budget below. The stiff penetration term needs more than a
  /// smooth energy: with 25, 70 of 1770 val frames ran out (configs/eval.yaml, `w_pen` 1000 and
  /// `w_pθ` 0.3, the earlier model); with 60 and the defaults, none.
  int full_max_iterations = 60;
  /// The fit's budget in work: the residual rows it evaluates, summed over the solver's
  /// iterations of both stages (each iteration counts the problem's rows: 3 a correspondence, 1 a
  /// penetration candidate, one a prior's parameter, 63 the acceleration). Checked after each
  /// iteration; past it the solve ends at its best point, `kBudgetExhausted`. It counts work,
  /// not time, so a frame stops at the same point on every run and every host, whatever else the
  /// host runs: the scores of `toch eval` do not depend on its load.
  ///
  /// A row costs about 0.55 µs of CPU on the reference host (the README's; 0.4-0.9 µs over the
  /// val fits of two `toch eval` runs side by side), as the rows' Jacobians and the normal
  /// equations dominate an iteration. 25000 rows are about 14 ms there. On the val split of two
  /// dataset seeds, the most a `stream` or `fit_only` fit used was 27800 rows (17 ms of CPU, on
  /// one fit of 13368), the 99.9th percentile 15100-18400.
  std::int64_t work_budget_rows = 25000;
  /// The real-time guard: a CPU-time budget of one `Fit`, seconds, the CPU time of the calling
  /// thread (`CLOCK_THREAD_CPUTIME_ID`) from the call's start, both stages and the set-up
  /// included, checked with the work budget. Running out is `kBudgetExhausted` with
  /// `FitResult::cpu_time_ran_out`. It is there for a host much slower than the reference, where
  /// the work budget would take longer than a frame: 25 ms lets the work budget bind first at up
  /// to 1 µs a row, more than any val fit took, and leaves a 30 Hz tracker's 33 ms the field and
  /// the network (1-2 ms). A thread's CPU time for the same work varies with the host's load
  /// (caches, memory bandwidth), so a fit that hits the guard is not reproducible: `toch eval`
  /// counts them apart (`fit_cpu_guard_hits`), and on the reference host there are none.
  double time_budget_s = 0.025;
  /// Ceres' relative cost decrease below which a stage has converged. The stiff penetration term
  /// (`w_pen` 1000) slows the last steps: at 1e-6, 51 of 297 frames of `toch bench` ran out of
  /// a 10 ms budget; at 1e-3, 6. At 1e-2 the last, slow steps of a contact frame (under 1% each)
  /// are left to the next frame's warm start: the fit's p99 in `toch bench` went from 17 to
  /// 12 ms, and every val set scored the same or better (configs/eval.yaml: MPJPE within 0.1 mm,
  /// B's IV 0.036 -> 0.010 cm³, as no frame reached the budget any more).
  double function_tolerance = 1e-2;
  /// Ceres' relative step size below which a stage has converged.
  double parameter_tolerance = 1e-8;
  /// Levenberg–Marquardt's first trust-region radius (the inverse of its first damping). Ceres'
  /// default, 1e4, starts with an all but undamped Gauss-Newton step, which on a contact frame
  /// pushed fingers into the object and was rejected three or four times before a step was
  /// taken. A warm start lies close to its solution; 10 damps the first step a little. Against
  /// 1e4, on val (configs/eval.yaml): the tracker set's IV 0.169 -> 0.128 cm³ and C-IoU 11.3 ->
  /// 11.9%, the other sets within 0.03 mm MPJPE; in `toch bench`, the fit's p50 0.2 ms higher
  /// and its p99 0.2 ms lower.
  double initial_trust_region_radius = 10.0;

  /// A fit whose 21 keypoints lie farther than this from the tracker's, on average (MPJPE), is
  /// `kDiverged`, metres. Tracking noise of 2 cm gives an MPJPE of about 32 mm (paper Table 1).
  double max_deviation_m = 0.05;
  /// A correspondence whose target lies farther than this from its hand point on the tracker's
  /// hand is dropped before the solve (`GateByObservation`), metres; 0 keeps every one. As a grasp
  /// is released, the denoiser's memory holds the contact for a few frames while the tracked hand
  /// leaves: ungated, the fit followed the field back to the object, up to 5-6 cm from the
  /// tracker. 2.5 cm, chosen on val over {2, 2.5, 3, 3.5, 4} cm, lowered the refiner's MPJPE on
  /// every set (B 10.7 -> 9.18 mm, T0.02 14.0 -> 12.7 mm) with C-IoU within 0.2 points or higher;
  /// at 2 cm it cut the good targets of T0.02's 2 cm noise too (IV 0.0036 -> 1.4 cm³). It must
  /// exceed the smoothed tracker's error: raise it for a noisier tracker. The refiner gives each
  /// frame a gate set by its stream's noise instead (correspondence_gate.h, `Fit`'s
  /// `correspondence_gate_m`); this one serves a stream's first frames, before its noise is known.
  double correspondence_gate_m = 0.025;

  /// Every weight and tolerance must be finite and non-negative (the correspondence weight and
  /// the budget positive), the threshold in [0, 1], the counts positive.
  Status Validate() const;
};

enum class FitStatus {
  /// Both stages met a convergence tolerance within the budget: use `params`.
  kConverged,
  /// The work budget, the full stage's iteration cap or the CPU-time guard ran out first:
  /// `params` is the solver's best point, which passed the same checks as a converged fit.
  kBudgetExhausted,
  /// A non-finite value, a cost increase, a Ceres failure, or a result farther than
  /// `max_deviation_m` from the tracker's observation: pass the tracker through.
  kDiverged,
};

/// "converged", "budget_exhausted" or "diverged".
std::string_view FitStatusName(FitStatus status);

struct FitResult {
  /// The fitted right hand: the best point the solver reached (the warm start when it could not
  /// start). After `kBudgetExhausted` it is not converged (`usable()` is false) but it is at no
  /// higher energy than the warm start: the refiner sends it, and warm-starts the next frame
  /// from it.
  HandParams params;
  FitStatus status = FitStatus::kDiverged;
  /// Levenberg–Marquardt iterations over both stages (accepted and rejected steps).
  int iterations = 0;
  /// Wall-clock time of `Fit`, nanoseconds.
  int64_t time_ns = 0;
  /// CPU time of the calling thread in `Fit`, nanoseconds: what `time_budget_s` counts.
  int64_t cpu_time_ns = 0;
  /// Residual rows evaluated: what `work_budget_rows` counts.
  int64_t work_rows = 0;
  /// Whether the CPU-time guard, not the work budget or the iteration cap, ended the fit: the
  /// one way the outcome depends on the host's load.
  bool cpu_time_ran_out = false;
  /// `E` at the warm start and at the result (the energy above: the sum of weighted squares).
  double initial_cost = 0.0;
  double final_cost = 0.0;
  /// Object points fitted (those above the contact threshold, at most `max_correspondences`).
  int num_correspondences = 0;
  /// Candidate vertices inside the object at the result.
  int num_penetrating = 0;
  /// MPJPE of the result against the tracker's observation, metres.
  double deviation_m = 0.0;
  /// Ceres' reason for stopping the last stage that ran, or the fitter's for `kDiverged`.
  std::string message;

  bool usable() const { return status == FitStatus::kConverged; }
};

/// Fits the hand to one frame. Immutable after construction: `Fit` may run concurrently on
/// several streams.
class Fitter {
 public:
  /// Builds the canonical template's ray scene once (for `Proj_Y`). Throws
  /// `std::invalid_argument` for invalid options. Precondition: `model` and `device` outlive the
  /// fitter.
  Fitter(const HandModel& model, const RayDevice& device, const FitterOptions& options = {});

  /// Fits one frame (see the file comment). `object` is the object's closed mesh in the same
  /// frame, for the penetration term; null skips it. `correspondence_gate_m`, when given, is this
  /// frame's gate in place of `options().correspondence_gate_m` (the refiner's, set by the
  /// stream's noise: correspondence_gate.h); 0 keeps every correspondence. Throws
  /// `std::invalid_argument` when a hand is not right, the field's arrays disagree in size, or
  /// the gate is negative or not finite.
  FitResult Fit(const PredictedField& field, const HandParams& observed,
                const FitHistory& history = {}, const RayScene* object = nullptr,
                std::optional<double> correspondence_gate_m = std::nullopt) const;

  const FitterOptions& options() const { return options_; }
  const SkinningModel& skinning() const { return skinning_; }

 private:
  FitterOptions options_;
  SkinningModel skinning_;
  RayScene template_scene_;
};

}  // namespace toch
