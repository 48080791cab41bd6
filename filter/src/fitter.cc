#include "toch/filter/fitter.h"

#include <ceres/iteration_callback.h>
#include <ceres/problem.h>
#include <ceres/solver.h>
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>

#include "toch/core/metrics.h"

namespace toch {
namespace {

using Clock = std::chrono::steady_clock;

/// Where `Proj_Y` first looks for the template's closest point, metres: a predicted `ŷ` lies
/// within millimetres of the template.
constexpr float kProjectionSearchRadiusM = 0.01f;
/// Relative slack on "the cost went up", for the rounding of two evaluations of one point.
constexpr double kCostIncreaseTolerance = 1e-9;

bool NonNegative(double x) { return std::isfinite(x) && x >= 0.0; }
bool Positive(double x) { return std::isfinite(x) && x > 0.0; }

/// CPU time consumed by the calling thread, nanoseconds (`CLOCK_THREAD_CPUTIME_ID`): what the
/// fit itself spent, whatever else the host runs.
std::int64_t ThreadCpuNs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

/// Ends a solve, keeping its best point, once the fit has spent its budget: `max_work` residual
/// rows evaluated over the solver's iterations (deterministic: the same frame stops at the same
/// point on any host), or `cpu_budget_s` of the calling thread's CPU time since `start_ns` (the
/// real-time guard). Ceres calls it after every iteration, so a fit overruns by at most one.
class FitBudget : public ceres::IterationCallback {
 public:
  FitBudget(std::int64_t start_ns, double cpu_budget_s, std::int64_t max_work)
      : start_ns_(start_ns),
        cpu_budget_ns_(static_cast<std::int64_t>(cpu_budget_s * 1e9)),
        max_work_(max_work) {}

  /// The residual rows that each iteration of the coming solve evaluates.
  void set_rows(int rows) { rows_ = rows; }

  ceres::CallbackReturnType operator()(const ceres::IterationSummary&) override {
    work_ += rows_;
    return Check() ? ceres::SOLVER_TERMINATE_SUCCESSFULLY : ceres::SOLVER_CONTINUE;
  }
  /// Whether the budget is spent, recording which part ran out: the work before the CPU time.
  bool Check() {
    if (work_ >= max_work_) {
      ran_out_ = RanOut::kWork;
    } else if (ThreadCpuNs() - start_ns_ >= cpu_budget_ns_) {
      ran_out_ = RanOut::kCpuTime;
    }
    return ran_out();
  }
  /// Whether a `Check` found the budget spent, and whether the CPU-time guard was the part.
  bool ran_out() const { return ran_out_ != RanOut::kNone; }
  bool cpu_ran_out() const { return ran_out_ == RanOut::kCpuTime; }
  std::int64_t work() const { return work_; }
  std::int64_t used_ns() const { return ThreadCpuNs() - start_ns_; }

 private:
  enum class RanOut { kNone, kWork, kCpuTime };

  std::int64_t start_ns_;
  std::int64_t cpu_budget_ns_;
  std::int64_t max_work_;
  int rows_ = 0;
  std::int64_t work_ = 0;
  RanOut ran_out_ = RanOut::kNone;
};

bool AllFinite(const HandParams& p) {
  for (double x : p.pose) {
    if (!std::isfinite(x)) return false;
  }
  for (double x : p.betas) {
    if (!std::isfinite(x)) return false;
  }
  for (double x : p.trans) {
    if (!std::isfinite(x)) return false;
  }
  return true;
}

/// `Σ_i w_i ‖x − x_i‖²` over one parameter block, rewritten as `W ‖x − x̄‖² + C` with
/// `W = Σ_i w_i`, `x̄ = Σ_i w_i x_i / W` and `C = Σ_i w_i ‖x_i − x̄‖²`.
class BlockQuadratic {
 public:
  explicit BlockQuadratic(int size) : size_(size) {}

  void Add(const double* target, double weight) {
    if (weight > 0.0) terms_.push_back({std::vector<double>(target, target + size_), weight});
  }
  double weight() const {
    double w = 0.0;
    for (const Term& t : terms_) w += t.weight;
    return w;
  }
  std::vector<double> mean() const {
    std::vector<double> m(size_, 0.0);
    const double w = weight();
    for (const Term& t : terms_) {
      for (int i = 0; i < size_; ++i) m[i] += t.weight / w * t.target[i];
    }
    return m;
  }
  double constant() const {
    const std::vector<double> m = mean();
    double c = 0.0;
    for (const Term& t : terms_) {
      for (int i = 0; i < size_; ++i) c += t.weight * (t.target[i] - m[i]) * (t.target[i] - m[i]);
    }
    return c;
  }

 private:
  struct Term {
    std::vector<double> target;
    double weight;
  };
  int size_;
  std::vector<Term> terms_;
};

}  // namespace

std::vector<Correspondence> SelectCorrespondences(const PredictedField& field,
                                                  double contact_threshold, int max_correspondences,
                                                  const RayScene& template_scene,
                                                  const Faces& faces, double* weight,
                                                  double falloff_m) {
  std::vector<int> contacts;
  for (int i = 0; i < field.size(); ++i) {
    if (field.contact_probability(i) >= contact_threshold && std::isfinite(field.distance(i)) &&
        field.hand_points.row(i).allFinite() && field.points.row(i).allFinite() &&
        field.normals.row(i).allFinite()) {
      contacts.push_back(i);
    }
  }
  const size_t total = contacts.size();
  const size_t kept = std::min(total, static_cast<size_t>(max_correspondences));
  if (kept < total) *weight *= static_cast<double>(total) / static_cast<double>(kept);

  std::vector<Correspondence> correspondences;
  for (size_t k = 0; k < kept; ++k) {
    const int i = contacts[k * total / kept];
    const auto closest =
        ClosestNear(template_scene, field.hand_points.row(i).transpose(), kProjectionSearchRadiusM);
    if (!closest) continue;
    Correspondence c;
    for (int j = 0; j < 3; ++j) c.vertices[j] = faces(closest->face, j);
    c.barycentric = Vec3d(1.0 - closest->u - closest->v, closest->u, closest->v);
    c.target =
        (field.points.row(i) + field.distance(i) * field.normals.row(i)).cast<double>().transpose();
    c.weight = falloff_m > 0.0 ? 1.0 / (1.0 + std::abs(field.distance(i)) / falloff_m) : 1.0;
    correspondences.push_back(c);
  }
  return correspondences;
}

std::vector<Correspondence> GateByObservation(const std::vector<Correspondence>& correspondences,
                                              const Points3f& observed_vertices, double gate_m) {
  std::vector<Correspondence> kept;
  kept.reserve(correspondences.size());
  for (const Correspondence& c : correspondences) {
    Vec3d p = Vec3d::Zero();
    for (int k = 0; k < 3; ++k) {
      p += c.barycentric[k] * observed_vertices.row(c.vertices[k]).transpose().cast<double>();
    }
    if ((p - c.target).norm() <= gate_m) kept.push_back(c);
  }
  return kept;
}

Status FitterOptions::Validate() const {
  if (!std::isfinite(contact_threshold) || contact_threshold < 0.0 || contact_threshold > 1.0) {
    return ViolatedConstraint("FitterOptions::contact_threshold", contact_threshold,
                              "0 <= contact_threshold <= 1");
  }
  if (!Positive(correspondence_weight)) {
    return ViolatedConstraint("FitterOptions::correspondence_weight", correspondence_weight,
                              "finite and > 0");
  }
  const std::pair<const char*, double> weights[] = {
      {"prior_pose_weight", prior_pose_weight},
      {"prior_trans_weight", prior_trans_weight},
      {"smoothness_weight", smoothness_weight},
      {"acceleration_weight", acceleration_weight},
      {"shape_weight", shape_weight},
      {"prior_shape_weight", prior_shape_weight},
      {"pose_norm_weight", pose_norm_weight},
      {"penetration_weight", penetration_weight},
      {"penetration_margin_m", penetration_margin_m},
      {"near_surface_m", near_surface_m},
      {"near_surface_scale", near_surface_scale},
      {"correspondence_falloff_m", correspondence_falloff_m},
      {"correspondence_gate_m", correspondence_gate_m},
      {"function_tolerance", function_tolerance},
      {"parameter_tolerance", parameter_tolerance},
  };
  for (const auto& [name, value] : weights) {
    if (!NonNegative(value)) {
      return ViolatedConstraint(std::string("FitterOptions::") + name, value, "finite and >= 0");
    }
  }
  if (max_correspondences < 1) {
    return ViolatedConstraint("FitterOptions::max_correspondences", max_correspondences, ">= 1");
  }
  if (rigid_max_iterations < 1) {
    return ViolatedConstraint("FitterOptions::rigid_max_iterations", rigid_max_iterations, ">= 1");
  }
  if (full_max_iterations < 1) {
    return ViolatedConstraint("FitterOptions::full_max_iterations", full_max_iterations, ">= 1");
  }
  if (!Positive(initial_trust_region_radius)) {
    return ViolatedConstraint("FitterOptions::initial_trust_region_radius",
                              initial_trust_region_radius, "finite and > 0");
  }
  if (work_budget_rows < 1) {
    return ViolatedConstraint("FitterOptions::work_budget_rows", work_budget_rows, ">= 1");
  }
  if (!Positive(time_budget_s)) {
    return ViolatedConstraint("FitterOptions::time_budget_s", time_budget_s, "finite and > 0");
  }
  if (!Positive(max_deviation_m)) {
    return ViolatedConstraint("FitterOptions::max_deviation_m", max_deviation_m, "finite and > 0");
  }
  return Status::Ok();
}

std::string_view FitStatusName(FitStatus status) {
  switch (status) {
    case FitStatus::kConverged:
      return "converged";
    case FitStatus::kBudgetExhausted:
      return "budget_exhausted";
    case FitStatus::kDiverged:
      return "diverged";
  }
  return "diverged";
}

Fitter::Fitter(const HandModel& model, const RayDevice& device, const FitterOptions& options)
    : options_(options), skinning_(model), template_scene_(device, model.Template(Side::kRight)) {
  const Status status = options.Validate();
  if (!status.ok()) throw std::invalid_argument(status.message());
}

FitResult Fitter::Fit(const PredictedField& field, const HandParams& observed,
                      const FitHistory& history, const RayScene* object,
                      std::optional<double> correspondence_gate_m) const {
  const Clock::time_point start = Clock::now();
  FitBudget budget(ThreadCpuNs(), options_.time_budget_s, options_.work_budget_rows);
  if (correspondence_gate_m &&
      !(std::isfinite(*correspondence_gate_m) && *correspondence_gate_m >= 0.0)) {
    throw std::invalid_argument(
        "Fitter::Fit: correspondence_gate_m = " + std::to_string(*correspondence_gate_m) +
        " must be finite and >= 0");
  }
  const int n = field.size();
  if (field.normals.rows() != n || field.contact_probability.size() != n ||
      field.distance.size() != n || field.hand_points.rows() != n) {
    throw std::invalid_argument("Fitter::Fit: the field's arrays differ in length");
  }
  if (observed.side != Side::kRight ||
      (history.previous && history.previous->side != Side::kRight) ||
      (history.before_previous && history.before_previous->side != Side::kRight)) {
    throw std::invalid_argument(
        "Fitter::Fit: hands must be right hands; mirror a left hand's frame (see fitter.h)");
  }
  const FitterOptions& o = options_;
  const HandModel& model = skinning_.model();

  double correspondence_weight = o.correspondence_weight;
  std::vector<Correspondence> correspondences =
      SelectCorrespondences(field, o.contact_threshold, o.max_correspondences, template_scene_,
                            model.data().faces, &correspondence_weight, o.correspondence_falloff_m);
  const double gate_m = correspondence_gate_m.value_or(o.correspondence_gate_m);
  if (gate_m > 0.0 && !correspondences.empty()) {
    correspondences = GateByObservation(correspondences, model.Pose(observed).vertices, gate_m);
  }
  std::vector<int> tracked;
  for (const Correspondence& c : correspondences) {
    tracked.insert(tracked.end(), c.vertices.begin(), c.vertices.end());
  }

  const HandParams& warm = history.previous ? *history.previous : observed;
  std::vector<int> candidates;
  if (object != nullptr && o.penetration_weight > 0.0) {
    candidates = PenetrationCandidates(model.Pose(warm).vertices, *object, o.penetration_margin_m);
  }
  const bool acceleration =
      history.previous && history.before_previous && o.acceleration_weight > 0.0;

  HandBlocks blocks = HandBlocks::FromParams(warm);
  tracked.insert(tracked.end(), candidates.begin(), candidates.end());
  HandKinematics kinematics(skinning_, tracked, acceleration);
  std::unique_ptr<PenetrationTracker> penetration;
  if (!candidates.empty()) {
    std::vector<int> slots;
    for (int v : candidates) slots.push_back(kinematics.slot(v));
    penetration = std::make_unique<PenetrationTracker>(
        *object, std::move(slots), static_cast<float>(o.penetration_margin_m),
        NearSurfaceOptions{static_cast<float>(o.near_surface_m), o.near_surface_scale});
  }
  HandEvaluationCallback callback(&blocks, &kinematics, penetration.get());

  ceres::Problem::Options problem_options;
  problem_options.evaluation_callback = &callback;
  ceres::Problem problem(problem_options);
  double* global = blocks.global.data();
  double* articulation = blocks.articulation.data();
  double* betas = blocks.betas.data();
  double* trans = blocks.trans.data();

  for (const Correspondence& c : correspondences) {
    problem.AddResidualBlock(new CorrespondenceCost(&kinematics, c.vertices, c.barycentric,
                                                    c.target, correspondence_weight * c.weight),
                             nullptr, global, articulation, betas, trans);
  }
  if (penetration) {
    problem.AddResidualBlock(
        new PenetrationCost(&kinematics, penetration.get(), o.penetration_weight), nullptr, global,
        articulation, betas, trans);
  }
  if (acceleration) {
    problem.AddResidualBlock(
        new KeypointTargetCost(
            &kinematics,
            AccelerationTargets(skinning_.ComputeKeypoints(*history.previous),
                                skinning_.ComputeKeypoints(*history.before_previous)),
            UniformKeypointWeights(o.acceleration_weight)),
        nullptr, global, articulation, betas, trans);
  }
  // The quadratic pulls on each block (prior, smoothness, regulariser) merged into one residual
  // block per parameter block: one row per parameter instead of one per parameter and term.
  const HandBlocks observed_blocks = HandBlocks::FromParams(observed);
  const HandBlocks previous_blocks = HandBlocks::FromParams(history.previous.value_or(observed));
  const HandBlocks zero;
  const double smoothness = history.previous ? o.smoothness_weight : 0.0;
  BlockQuadratic global_pull(kGlobalBlockSize), articulation_pull(kArticulationBlockSize),
      betas_pull(kNumBetas), trans_pull(kTransBlockSize);
  global_pull.Add(observed_blocks.global.data(), o.prior_pose_weight);
  global_pull.Add(previous_blocks.global.data(), smoothness);
  articulation_pull.Add(observed_blocks.articulation.data(), o.prior_pose_weight);
  articulation_pull.Add(previous_blocks.articulation.data(), smoothness);
  articulation_pull.Add(zero.articulation.data(), o.pose_norm_weight);
  betas_pull.Add(zero.betas.data(), o.shape_weight);
  betas_pull.Add(observed_blocks.betas.data(), o.prior_shape_weight);
  trans_pull.Add(observed_blocks.trans.data(), o.prior_trans_weight);
  double constant_cost = 0.0;
  const std::pair<BlockQuadratic*, double*> pulls[] = {{&global_pull, global},
                                                       {&articulation_pull, articulation},
                                                       {&betas_pull, betas},
                                                       {&trans_pull, trans}};
  for (const auto& [pull, block] : pulls) {
    if (pull->weight() <= 0.0) continue;
    const std::vector<double> mean = pull->mean();
    problem.AddResidualBlock(
        new BlockPriorCost(mean.data(), static_cast<int>(mean.size()), pull->weight()), nullptr,
        block);
    constant_cost += pull->constant();
  }

  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
  solver_options.num_threads = 1;
  solver_options.logging_type = ceres::SILENT;
  solver_options.function_tolerance = o.function_tolerance;
  solver_options.parameter_tolerance = o.parameter_tolerance;
  solver_options.initial_trust_region_radius = o.initial_trust_region_radius;
  solver_options.callbacks.push_back(&budget);

  FitResult result;
  result.num_correspondences = static_cast<int>(correspondences.size());
  bool exhausted = false;
  bool failed = false;
  bool first_stage = true;
  const auto set_constant = [&](double* block, bool constant) {
    if (!problem.HasParameterBlock(block)) return;
    if (constant) {
      problem.SetParameterBlockConstant(block);
    } else {
      problem.SetParameterBlockVariable(block);
    }
  };
  // The fit ran out of budget; `when` ends the message that names the part of it.
  const auto budget_ran_out = [&](const char* when) {
    exhausted = true;
    result.cpu_time_ran_out = budget.cpu_ran_out();
    result.message =
        std::string(result.cpu_time_ran_out ? "the CPU-time guard" : "the work budget") + when;
  };
  const auto run_stage = [&](int max_iterations, bool is_last) {
    if (budget.Check()) {
      budget_ran_out(" was spent before the solve");
      return;
    }
    solver_options.max_num_iterations = max_iterations;
    budget.set_rows(problem.NumResiduals());
    callback.Invalidate();
    ceres::Solver::Summary summary;
    ceres::Solve(solver_options, &problem, &summary);
    result.iterations += summary.num_successful_steps + summary.num_unsuccessful_steps;
    result.message = summary.message;
    if (first_stage) result.initial_cost = 2.0 * summary.initial_cost + constant_cost;
    first_stage = false;
    result.final_cost = 2.0 * summary.final_cost + constant_cost;
    if (summary.termination_type == ceres::FAILURE ||
        summary.termination_type == ceres::USER_FAILURE) {
      failed = true;
    } else if (budget.ran_out()) {
      budget_ran_out(" ran out");
    } else if (summary.termination_type == ceres::NO_CONVERGENCE && is_last) {
      exhausted = true;
      result.message = "the full stage reached its iteration cap";
    }
  };

  if (!history.previous || o.rigid_stage_when_warm) {
    set_constant(articulation, true);
    set_constant(betas, true);
    run_stage(o.rigid_max_iterations, /*is_last=*/false);
  }
  if (!exhausted && !failed) {
    set_constant(articulation, false);
    set_constant(betas, !o.optimize_shape);
    run_stage(o.full_max_iterations, /*is_last=*/true);
  }

  result.params = blocks.ToParams();
  if (penetration) {
    callback.Invalidate();
    callback.PrepareForEvaluation(/*evaluate_jacobians=*/false, /*new_evaluation_point=*/true);
    result.num_penetrating = penetration->num_penetrating();
  }
  const bool finite = AllFinite(result.params) && std::isfinite(result.final_cost);
  if (finite) {
    result.deviation_m = 1e-3 * MpjpeMm(skinning_.ComputeKeypoints(result.params),
                                        skinning_.ComputeKeypoints(observed));
  }
  if (!finite) {
    result.status = FitStatus::kDiverged;
    result.message = "non-finite parameters or cost";
  } else if (failed) {
    result.status = FitStatus::kDiverged;
  } else if (result.final_cost >
             result.initial_cost * (1.0 + kCostIncreaseTolerance) + kCostIncreaseTolerance) {
    result.status = FitStatus::kDiverged;
    result.message = "the cost increased";
  } else if (result.deviation_m > o.max_deviation_m) {
    result.status = FitStatus::kDiverged;
    std::ostringstream out;
    out << "the fit lies " << result.deviation_m << " m (MPJPE) from the observation, over "
        << o.max_deviation_m;
    result.message = out.str();
  } else if (exhausted) {
    result.status = FitStatus::kBudgetExhausted;
  } else {
    result.status = FitStatus::kConverged;
  }
  // The CPU time first: its interval lies within the wall-clock one.
  result.cpu_time_ns = budget.used_ns();
  result.work_rows = budget.work();
  result.time_ns =
      std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - start).count();
  return result;
}

}  // namespace toch
