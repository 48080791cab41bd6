#include "toch/filter/keypoint_fitter.h"

#include <ceres/problem.h>
#include <ceres/solver.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

namespace toch {
namespace {

constexpr int kMinPalmKeypoints = kMinObservedPalmKeypoints;
constexpr int kMinKeypoints = kMinObservedKeypoints;

Status Positive(const char* name, double value) {
  if (std::isfinite(value) && value > 0.0) return Status::Ok();
  return Status::Error(std::string("KeypointFitterOptions::") + name + " = " +
                       std::to_string(value) + " must be positive and finite");
}

/// The rotation `R` and translation `t` minimising `Σ ‖R a_i + t − b_i‖²` (Kabsch) over `rows`
/// (all rows when empty).
template <typename A, typename B>
Eigen::Isometry3d AlignRigidly(const A& a, const B& b, const std::vector<int>& rows) {
  std::vector<int> all;
  if (rows.empty()) {
    for (int i = 0; i < static_cast<int>(a.rows()); ++i) all.push_back(i);
  }
  const std::vector<int>& used = rows.empty() ? all : rows;
  Vec3d mean_a = Vec3d::Zero(), mean_b = Vec3d::Zero();
  for (int i : used) {
    mean_a += a.row(i).transpose().template cast<double>();
    mean_b += b.row(i).transpose().template cast<double>();
  }
  mean_a /= static_cast<double>(used.size());
  mean_b /= static_cast<double>(used.size());
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  for (int i : used) {
    covariance += (b.row(i).transpose().template cast<double>() - mean_b) *
                  (a.row(i).transpose().template cast<double>() - mean_a).transpose();
  }
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(covariance,
                                              Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d correction = Eigen::Matrix3d::Identity();
  correction(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0.0 ? -1.0 : 1.0;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = svd.matrixU() * correction * svd.matrixV().transpose();
  T.translation() = mean_b - T.linear() * mean_a;
  return T;
}

/// Checks the observation; returns the rows with a confidence above 0.
std::vector<int> ObservedRows(const KeypointObservation& observation) {
  std::vector<int> rows;
  int palm = 0;
  for (int k = 0; k < kNumKeypoints; ++k) {
    const double c = observation.confidence[k];
    if (!(c >= 0.0 && c <= 1.0)) {
      throw std::invalid_argument("keypoint " + std::to_string(k) + ": confidence " +
                                  std::to_string(c) + " is outside [0, 1]");
    }
    if (c == 0.0) continue;
    if (!observation.positions.row(k).allFinite()) {
      throw std::invalid_argument("keypoint " + std::to_string(k) + ": its position is not finite");
    }
    rows.push_back(k);
    for (int p : kPalmKeypoints) palm += p == k ? 1 : 0;
  }
  if (palm < kMinPalmKeypoints || static_cast<int>(rows.size()) < kMinKeypoints) {
    throw std::invalid_argument(
        "too few keypoints to fit a hand: " + std::to_string(rows.size()) + " observed, " +
        std::to_string(palm) + " of them on the palm (the wrist and the five finger bases); at " +
        "least " + std::to_string(kMinKeypoints) + " and " + std::to_string(kMinPalmKeypoints) +
        " on the palm need a confidence above 0");
  }
  return rows;
}

}  // namespace

Status KeypointFitterOptions::Validate() const {
  for (auto [name, value] : {std::pair{"keypoint_sigma_m", keypoint_sigma_m},
                             {"temporal_sigma_rad", temporal_sigma_rad},
                             {"rest_sigma_rad", rest_sigma_rad},
                             {"shape_sigma", shape_sigma},
                             {"limit_sigma_rad", limit_sigma_rad},
                             {"off_axis_sigma_rad", off_axis_sigma_rad},
                             {"articulation_bound_rad", articulation_bound_rad}}) {
    if (Status s = Positive(name, value); !s.ok()) return s;
  }
  if (shape_frames < 0) {
    return Status::Error("KeypointFitterOptions::shape_frames = " + std::to_string(shape_frames) +
                         " must be >= 0");
  }
  if (first_max_iterations < 1 || warm_max_iterations < 1) {
    return Status::Error(
        "KeypointFitterOptions: first_max_iterations = " + std::to_string(first_max_iterations) +
        " and warm_max_iterations = " + std::to_string(warm_max_iterations) + " must be >= 1");
  }
  return Status::Ok();
}

KeypointFitter::KeypointFitter(const HandModel& model, const KeypointFitterOptions& options)
    : options_(options), skinning_(model), axes_(model) {
  if (Status s = options_.Validate(); !s.ok()) throw std::invalid_argument(s.message());
}

void KeypointFitter::SetShape(const std::array<double, kNumBetas>& betas) {
  given_shape_ = betas;
  if (previous_) previous_->betas = betas;
}

void KeypointFitter::Reset() {
  previous_.reset();
  given_shape_.reset();
  frames_ = 0;
}

HandBlocks KeypointFitter::Rest() const {
  HandBlocks blocks;
  if (given_shape_) blocks.betas = *given_shape_;
  return blocks;
}

HandBlocks KeypointFitter::RestMoved(const Eigen::Isometry3d& rest_to_observed) const {
  HandBlocks blocks = Rest();
  // MANO turns the hand about its wrist: p = R (x − J₀) + J₀ + trans.
  const Vec3d wrist = skinning_.ComputeKeypoints(blocks.ToParams()).row(0).transpose();
  const Eigen::AngleAxisd rotation(rest_to_observed.linear());
  Eigen::Map<Vec3d>(blocks.global.data()) = rotation.angle() * rotation.axis();
  Eigen::Map<Vec3d>(blocks.trans.data()) = rest_to_observed * wrist - wrist;
  return blocks;
}

int KeypointFitter::Solve(HandKinematics& kinematics, ceres::CostFunction* data,
                          HandBlocks& blocks) {
  const bool warm = previous_.has_value();
  const bool estimate_shape = !given_shape_ && frames_ < options_.shape_frames;
  HandEvaluationCallback callback(&blocks, &kinematics, nullptr);
  ceres::Problem::Options problem_options;
  problem_options.evaluation_callback = &callback;
  ceres::Problem problem(problem_options);
  double* global = blocks.global.data();
  double* articulation = blocks.articulation.data();
  double* betas = blocks.betas.data();
  double* trans = blocks.trans.data();

  problem.AddResidualBlock(data, nullptr, global, articulation, betas, trans);
  const std::array<double, kArticulationBlockSize> zeros{};
  problem.AddResidualBlock(
      new BlockPriorCost(zeros.data(), kArticulationBlockSize,
                         1.0 / (options_.rest_sigma_rad * options_.rest_sigma_rad)),
      nullptr, articulation);
  problem.AddResidualBlock(
      new JointLimitCost(axes_, 1.0 / (options_.limit_sigma_rad * options_.limit_sigma_rad),
                         1.0 / (options_.off_axis_sigma_rad * options_.off_axis_sigma_rad)),
      nullptr, articulation);
  if (warm) {
    problem.AddResidualBlock(
        new BlockPriorCost(previous_->articulation.data(), kArticulationBlockSize,
                           1.0 / (options_.temporal_sigma_rad * options_.temporal_sigma_rad)),
        nullptr, articulation);
  }
  problem.AddResidualBlock(new BlockPriorCost(zeros.data(), kNumBetas,
                                              1.0 / (options_.shape_sigma * options_.shape_sigma)),
                           nullptr, betas);
  if (!estimate_shape) problem.SetParameterBlockConstant(betas);
  for (int i = 0; i < kArticulationBlockSize; ++i) {
    blocks.articulation[i] = std::clamp(blocks.articulation[i], -options_.articulation_bound_rad,
                                        options_.articulation_bound_rad);
    problem.SetParameterLowerBound(articulation, i, -options_.articulation_bound_rad);
    problem.SetParameterUpperBound(articulation, i, options_.articulation_bound_rad);
  }

  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
  solver_options.max_num_iterations =
      warm ? options_.warm_max_iterations : options_.first_max_iterations;
  solver_options.num_threads = 1;
  solver_options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  callback.Invalidate();
  ceres::Solve(solver_options, &problem, &summary);

  // The kinematics at the solution, for the caller's residual.
  callback.Invalidate();
  callback.PrepareForEvaluation(/*evaluate_jacobians=*/false, /*new_evaluation_point=*/true);
  previous_ = blocks;
  ++frames_;
  return static_cast<int>(summary.iterations.size());
}

KeypointFitResult KeypointFitter::Fit(const KeypointObservation& observation) {
  const std::vector<int> rows = ObservedRows(observation);
  // An unobserved keypoint's position is never read: its weight is 0, and so is its target.
  Keypoints targets = Keypoints::Zero();
  for (int k : rows) targets.row(k) = observation.positions.row(k);
  const bool left = observation.side == Side::kLeft;
  if (left) targets.col(0) = -targets.col(0);

  std::vector<int> palm;
  for (int k : kPalmKeypoints) {
    if (observation.confidence[k] > 0.0) palm.push_back(k);
  }
  // A stream's first frame starts from the rest pose aligned by the palm, which the fingers do
  // not move.
  HandBlocks blocks =
      previous_
          ? *previous_
          : RestMoved(AlignRigidly(skinning_.ComputeKeypoints(Rest().ToParams()), targets, palm));

  HandKinematics kinematics(skinning_, {}, /*keypoints=*/true);
  KeypointWeights weights;
  const double inverse_variance = 1.0 / (options_.keypoint_sigma_m * options_.keypoint_sigma_m);
  for (int k = 0; k < kNumKeypoints; ++k) weights[k] = observation.confidence[k] * inverse_variance;
  KeypointFitResult result;
  result.iterations =
      Solve(kinematics, new KeypointTargetCost(&kinematics, targets, weights), blocks);

  double squared = 0.0;
  const Vec3d t(blocks.trans[0], blocks.trans[1], blocks.trans[2]);
  for (int k : rows) {
    const Vec3d p = kinematics.keypoint(k) + kinematics.keypoint_trans_gain(k) * t;
    squared += (p - targets.row(k).transpose()).squaredNorm();
  }
  result.params = blocks.ToParams();
  if (left) result.params = Mirrored(result.params);
  result.rms_m = std::sqrt(squared / static_cast<double>(rows.size()));
  return result;
}

KeypointFitResult KeypointFitter::FitVertices(const Points3f& vertices, Side side) {
  const int n = skinning_.num_vertices();
  if (vertices.rows() != n) {
    throw std::invalid_argument("FitVertices: " + std::to_string(vertices.rows()) +
                                " vertices given; the hand model has " + std::to_string(n));
  }
  if (!vertices.allFinite()) throw std::invalid_argument("FitVertices: a vertex is not finite");
  Points3f targets = vertices;
  const bool left = side == Side::kLeft;
  if (left) targets.col(0) = -targets.col(0);

  HandBlocks blocks = previous_
                          ? *previous_
                          : RestMoved(AlignRigidly(
                                skinning_.model().Pose(Rest().ToParams()).vertices, targets, {}));

  std::vector<int> all(static_cast<std::size_t>(n));
  for (int v = 0; v < n; ++v) all[static_cast<std::size_t>(v)] = v;
  HandKinematics kinematics(skinning_, all, /*keypoints=*/false);
  KeypointFitResult result;
  result.iterations =
      Solve(kinematics,
            new VertexTargetCost(&kinematics, targets,
                                 1.0 / (options_.keypoint_sigma_m * options_.keypoint_sigma_m)),
            blocks);

  double squared = 0.0;
  const Vec3d t(blocks.trans[0], blocks.trans[1], blocks.trans[2]);
  for (int v = 0; v < n; ++v) {
    squared +=
        (kinematics.position(kinematics.slot(v)) + t - targets.row(v).cast<double>().transpose())
            .squaredNorm();
  }
  result.params = blocks.ToParams();
  if (left) result.params = Mirrored(result.params);
  result.rms_m = std::sqrt(squared / static_cast<double>(n));
  return result;
}

}  // namespace toch
