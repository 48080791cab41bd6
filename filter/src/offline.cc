#include "toch/filter/offline.h"

#include <ceres/problem.h>
#include <ceres/solver.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>

#include "toch/core/mesh_repair.h"
#include "toch/core/metrics.h"
#include "toch/core/object_frame.h"
#include "toch/core/template_map.h"
#include "toch/filter/network_hand.h"

namespace toch::filter {
namespace {

using Clock = std::chrono::steady_clock;

/// Where `Proj_Y` first looks for the template's closest point, metres (as the streaming fitter).
constexpr float kProjectionSearchRadiusM = 0.01f;

std::int64_t NanosSince(Clock::time_point start) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - start).count();
}

bool NonNegative(double x) { return std::isfinite(x) && x >= 0.0; }

bool AllFinite(const HandParams& p) {
  const auto finite = [](double x) { return std::isfinite(x); };
  return std::all_of(p.pose.begin(), p.pose.end(), finite) &&
         std::all_of(p.betas.begin(), p.betas.end(), finite) &&
         std::all_of(p.trans.begin(), p.trans.end(), finite);
}

// --- Cost functions of the batch fit ---------------------------------------------------------

/// Pose smoothness between consecutive frames on one block: `r = √w (x_b − x_a)`, in the block's
/// units. Blocks: `x_a`, `x_b`, of equal size.
class BlockDifferenceCost : public ceres::CostFunction {
 public:
  BlockDifferenceCost(int size, double weight) : size_(size), sqrt_weight_(std::sqrt(weight)) {
    set_num_residuals(size);
    mutable_parameter_block_sizes()->push_back(size);
    mutable_parameter_block_sizes()->push_back(size);
  }

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    for (int i = 0; i < size_; ++i) {
      residuals[i] = sqrt_weight_ * (parameters[1][i] - parameters[0][i]);
    }
    if (jacobians == nullptr) return true;
    for (int b = 0; b < 2; ++b) {
      if (jacobians[b] == nullptr) continue;
      std::fill(jacobians[b], jacobians[b] + size_ * size_, 0.0);
      const double sign = b == 0 ? -sqrt_weight_ : sqrt_weight_;
      for (int i = 0; i < size_; ++i) jacobians[b][i * size_ + i] = sign;
    }
    return true;
  }

 private:
  int size_;
  double sqrt_weight_;
};

/// Joint acceleration over a triple of consecutive frames `(i−2, i−1, i)`, all three variable:
///
///   r_k = √w Σ_f a_f (p_k^f + g_k t^f),   (a_0, a_1, a_2) = (1, −2, 1),
///
/// for the 21 keypoints (`p_k^f` the keypoint without translation, `g_k` its translation gain),
/// 63 residuals in metres per frame². Blocks: `global`, `articulation`, `trans` of each frame in
/// order, then the distinct shape blocks the three frames read (`betas_block[f]` indexes them).
/// `∂r/∂β_b = √w Σ_{f: betas_block[f] = b} a_f ∂p^f/∂β`.
class TripleAccelerationCost : public ceres::CostFunction {
 public:
  TripleAccelerationCost(std::array<const HandKinematics*, 3> kinematics,
                         std::array<int, 3> betas_block, int num_betas_blocks, double weight)
      : kinematics_(kinematics), betas_block_(betas_block), sqrt_weight_(std::sqrt(weight)) {
    set_num_residuals(3 * kNumKeypoints);
    for (int f = 0; f < 3; ++f) {
      mutable_parameter_block_sizes()->push_back(kGlobalBlockSize);
      mutable_parameter_block_sizes()->push_back(kArticulationBlockSize);
      mutable_parameter_block_sizes()->push_back(kTransBlockSize);
    }
    for (int b = 0; b < num_betas_blocks; ++b) {
      mutable_parameter_block_sizes()->push_back(kNumBetas);
    }
  }

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    constexpr double kCoefficients[3] = {1.0, -2.0, 1.0};
    constexpr int kRows = 3 * kNumKeypoints;
    const int num_blocks = static_cast<int>(parameter_block_sizes().size());
    if (jacobians != nullptr) {
      for (int b = 0; b < num_blocks; ++b) {
        if (jacobians[b] != nullptr) {
          std::fill(jacobians[b], jacobians[b] + kRows * parameter_block_sizes()[b], 0.0);
        }
      }
    }
    PointJacobian J;
    for (int k = 0; k < kNumKeypoints; ++k) {
      Vec3d r = Vec3d::Zero();
      for (int f = 0; f < 3; ++f) {
        const HandKinematics& kin = *kinematics_[f];
        const double* trans = parameters[3 * f + 2];
        r += kCoefficients[f] *
             (kin.keypoint(k) + kin.keypoint_trans_gain(k) * Vec3d(trans[0], trans[1], trans[2]));
      }
      for (int a = 0; a < 3; ++a) residuals[3 * k + a] = sqrt_weight_ * r(a);
      if (jacobians == nullptr) continue;
      for (int f = 0; f < 3; ++f) {
        const HandKinematics& kin = *kinematics_[f];
        const double s = sqrt_weight_ * kCoefficients[f];
        double* global = jacobians[3 * f];
        double* articulation = jacobians[3 * f + 1];
        double* trans = jacobians[3 * f + 2];
        double* betas = jacobians[9 + betas_block_[f]];
        if (global == nullptr && articulation == nullptr && betas == nullptr && trans == nullptr) {
          continue;
        }
        kin.KeypointJacobian(k, &J);
        for (int a = 0; a < 3; ++a) {
          const int row = 3 * k + a;
          if (global != nullptr) {
            for (int c = 0; c < kGlobalBlockSize; ++c) {
              global[row * kGlobalBlockSize + c] = s * J(a, c);
            }
          }
          if (articulation != nullptr) {
            for (int c = 0; c < kArticulationBlockSize; ++c) {
              articulation[row * kArticulationBlockSize + c] = s * J(a, kGlobalBlockSize + c);
            }
          }
          if (betas != nullptr) {
            for (int c = 0; c < kNumBetas; ++c)
              betas[row * kNumBetas + c] += s * J(a, kNumPose + c);
          }
          if (trans != nullptr) trans[row * kTransBlockSize + a] = s * kin.keypoint_trans_gain(k);
        }
      }
    }
    return true;
  }

 private:
  std::array<const HandKinematics*, 3> kinematics_;
  std::array<int, 3> betas_block_;
  double sqrt_weight_;
};

/// Everything one frame contributes to the batch fit, at a stable address (cost functions and
/// callbacks point into it).
struct FrameState {
  /// The frame's parameters; `blocks.betas` mirrors the shape block the frame reads.
  HandBlocks blocks;
  HandBlocks observed;
  std::vector<Correspondence> correspondences;
  double correspondence_weight = 0.0;
  std::unique_ptr<HandKinematics> kinematics;
  std::unique_ptr<PenetrationTracker> penetration;
  std::unique_ptr<HandEvaluationCallback> callback;
};

/// Before each evaluation: copies the window's shape into the variable frames, then poses every
/// frame (`HandEvaluationCallback`). Fixed frames are posed once per solve.
class SequenceCallback : public ceres::EvaluationCallback {
 public:
  SequenceCallback(std::vector<FrameState*> variable, std::vector<FrameState*> fixed,
                   const double* betas)
      : variable_(std::move(variable)), fixed_(std::move(fixed)), betas_(betas) {}

  void PrepareForEvaluation(bool evaluate_jacobians, bool new_evaluation_point) override {
    for (FrameState* f : variable_) {
      std::copy(betas_, betas_ + kNumBetas, f->blocks.betas.begin());
      f->callback->PrepareForEvaluation(evaluate_jacobians, new_evaluation_point);
    }
    for (FrameState* f : fixed_) f->callback->PrepareForEvaluation(evaluate_jacobians, false);
  }

  void Invalidate() {
    for (FrameState* f : variable_) f->callback->Invalidate();
    for (FrameState* f : fixed_) f->callback->Invalidate();
  }

 private:
  std::vector<FrameState*> variable_;
  std::vector<FrameState*> fixed_;
  const double* betas_;
};

/// A denoised field at `samples` as the fit's input.
PredictedField ToPredicted(const SurfaceSamples& samples, const DenoisedField& denoised) {
  PredictedField p;
  p.points = samples.points;
  p.normals = samples.normals;
  p.contact_probability = denoised.c_prob;
  p.distance = denoised.d;
  p.hand_points = denoised.y;
  return p;
}

}  // namespace

// --- Windows ---------------------------------------------------------------------------------

std::vector<FrameRange> SlidingWindows(int num_frames, int window, int stride) {
  if (window < 1 || stride < 1 || stride > window) {
    throw std::invalid_argument("SlidingWindows: need window >= 1 and 1 <= stride <= window");
  }
  std::vector<FrameRange> out;
  if (num_frames <= 0) return out;
  if (num_frames <= window) return {{0, num_frames}};
  int start = 0;
  for (; start + window <= num_frames; start += stride) out.push_back({start, window});
  if (out.back().end() < num_frames) out.push_back({num_frames - window, window});
  return out;
}

std::string_view WindowBlendName(WindowBlend blend) {
  switch (blend) {
    case WindowBlend::kMostCentral:
      return "most_central";
    case WindowBlend::kAverage:
      return "average";
  }
  return "most_central";
}

std::optional<WindowBlend> ParseWindowBlend(std::string_view name) {
  if (name == "most_central") return WindowBlend::kMostCentral;
  if (name == "average") return WindowBlend::kAverage;
  return std::nullopt;
}

std::vector<DenoisedField> BlendWindows(const std::vector<FrameRange>& windows,
                                        const std::vector<std::vector<DenoisedField>>& outputs,
                                        int num_frames, WindowBlend blend) {
  if (windows.size() != outputs.size()) {
    throw std::invalid_argument("BlendWindows: one output per window is needed");
  }
  std::vector<DenoisedField> out(static_cast<size_t>(num_frames));
  if (blend == WindowBlend::kMostCentral) {
    std::vector<int> best(static_cast<size_t>(num_frames), -1);
    for (int t = 0; t < num_frames; ++t) {
      int margin = -1;
      for (size_t w = 0; w < windows.size(); ++w) {
        const FrameRange& r = windows[w];
        if (t < r.start || t >= r.end()) continue;
        const int m = std::min(t - r.start, r.end() - 1 - t);
        if (m > margin) {
          margin = m;
          best[t] = static_cast<int>(w);
        }
      }
      if (best[t] < 0) throw std::invalid_argument("BlendWindows: a frame is in no window");
      out[t] = outputs[best[t]].at(t - windows[best[t]].start);
    }
    return out;
  }
  std::vector<int> count(static_cast<size_t>(num_frames), 0);
  std::vector<Eigen::VectorXf> weight(static_cast<size_t>(num_frames));
  std::vector<std::vector<uint8_t>> queried(static_cast<size_t>(num_frames));
  for (size_t w = 0; w < windows.size(); ++w) {
    for (int k = 0; k < windows[w].size; ++k) {
      const int t = windows[w].start + k;
      const DenoisedField& f = outputs[w].at(k);
      DenoisedField& o = out[t];
      if (count[t] == 0) {
        o.c_prob = Eigen::VectorXf::Zero(f.size());
        o.d = Eigen::VectorXf::Zero(f.size());
        o.y = Points3f::Zero(f.size(), 3);
        weight[t] = Eigen::VectorXf::Zero(f.size());
        queried[t].assign(f.size(), 0);
      }
      ++count[t];
      o.c_prob += f.c_prob;
      weight[t] += f.c_prob;
      o.d += f.c_prob.cwiseProduct(f.d);
      o.y.array() += f.y.array().colwise() * f.c_prob.array();
      for (int i : f.queried) queried[t][i] = 1;
    }
  }
  for (int t = 0; t < num_frames; ++t) {
    if (count[t] == 0) throw std::invalid_argument("BlendWindows: a frame is in no window");
    DenoisedField& o = out[t];
    o.c_prob /= static_cast<float>(count[t]);
    for (int i = 0; i < o.size(); ++i) {
      const float w = weight[t](i);
      if (w > 0.0f) {
        o.d(i) /= w;
        o.y.row(i) /= w;
      }
      if (queried[t][i]) o.queried.push_back(i);
    }
  }
  return out;
}

// --- Options ---------------------------------------------------------------------------------

Status SequenceFitOptions::Validate() const {
  if (!(std::isfinite(max_deviation_m) && max_deviation_m >= 0.0)) {
    return ViolatedConstraint("SequenceFitOptions::max_deviation_m", max_deviation_m,
                              "finite and >= 0");
  }
  if (!std::isfinite(contact_threshold) || contact_threshold < 0.0 || contact_threshold > 1.0) {
    return ViolatedConstraint("SequenceFitOptions::contact_threshold", contact_threshold,
                              "0 <= contact_threshold <= 1");
  }
  if (!(std::isfinite(correspondence_weight) && correspondence_weight > 0.0)) {
    return ViolatedConstraint("SequenceFitOptions::correspondence_weight", correspondence_weight,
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
      {"function_tolerance", function_tolerance},
      {"parameter_tolerance", parameter_tolerance},
  };
  for (const auto& [name, value] : weights) {
    if (!NonNegative(value)) {
      return ViolatedConstraint(std::string("SequenceFitOptions::") + name, value,
                                "finite and >= 0");
    }
  }
  const std::pair<const char*, int> counts[] = {
      {"max_correspondences", max_correspondences},
      {"rigid_max_iterations", rigid_max_iterations},
      {"full_max_iterations", full_max_iterations},
      {"num_threads", num_threads},
  };
  for (const auto& [name, value] : counts) {
    if (value < 1) {
      return ViolatedConstraint(std::string("SequenceFitOptions::") + name, value, ">= 1");
    }
  }
  if (window < 0) {
    return ViolatedConstraint("SequenceFitOptions::window", window, ">= 0 (0: one joint problem)");
  }
  if (window > 0 && (stride < 1 || stride > window)) {
    return ViolatedConstraint("SequenceFitOptions::stride", stride,
                              "1 <= stride <= window when window > 0");
  }
  return Status::Ok();
}

Status FirstPassOptions::Validate() const {
  if (refiner.lookahead != 0) {
    return ViolatedConstraint("FirstPassOptions::refiner.lookahead", refiner.lookahead,
                              "0: the first pass is the causal refiner");
  }
  if (num_points <= 0) return ViolatedConstraint("FirstPassOptions::num_points", num_points, "> 0");
  return refiner.Validate();
}

Status OfflineOptions::Validate() const {
  if (first_pass) {
    if (Status s = first_pass->Validate(); !s.ok()) return s;
  }
  if (weights.empty()) {
    return Status::Error(
        "OfflineOptions::weights is empty. Violated constraint: a weights file is needed");
  }
  if (window < 1) return ViolatedConstraint("OfflineOptions::window", window, ">= 1");
  if (stride < 1 || stride > window) {
    return ViolatedConstraint("OfflineOptions::stride", stride, "1 <= stride <= window");
  }
  if (Status s = field.Validate(); !s.ok()) return s;
  if (Status s = denoiser.Validate(); !s.ok()) return s;
  return fit.Validate();
}

// --- Batch fit -------------------------------------------------------------------------------

SequenceFitter::SequenceFitter(const HandModel& model, const RayDevice& device,
                               const SequenceFitOptions& options)
    : options_(options), skinning_(model), template_scene_(device, model.Template(Side::kRight)) {
  if (Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
}

SequenceFitResult SequenceFitter::Fit(const std::vector<PredictedField>& fields,
                                      const std::vector<HandParams>& observed,
                                      const RayScene* object,
                                      const std::function<void(int, int)>& progress) const {
  const Clock::time_point start = Clock::now();
  const SequenceFitOptions& o = options_;
  const HandModel& model = skinning_.model();
  const int T = static_cast<int>(fields.size());
  if (observed.size() != fields.size()) {
    throw std::invalid_argument("SequenceFitter::Fit: fields and observations differ in length");
  }
  for (int i = 0; i < T; ++i) {
    const PredictedField& f = fields[i];
    const int n = f.size();
    if (f.normals.rows() != n || f.contact_probability.size() != n || f.distance.size() != n ||
        f.hand_points.rows() != n) {
      throw std::invalid_argument("SequenceFitter::Fit: frame " + std::to_string(i) +
                                  ": the field's arrays differ in length");
    }
    if (observed[i].side != Side::kRight) {
      throw std::invalid_argument(
          "SequenceFitter::Fit: hands must be right hands; mirror a left hand's sequence");
    }
  }
  SequenceFitResult result;
  result.params = observed;
  if (T == 0) {
    result.usable = true;
    return result;
  }

  const bool acceleration = o.acceleration_weight > 0.0;
  const bool penetration = object != nullptr && o.penetration_weight > 0.0;
  std::vector<std::unique_ptr<FrameState>> frames;
  std::array<double, kNumBetas> betas{};
  for (int i = 0; i < T; ++i) {
    for (int b = 0; b < kNumBetas; ++b) betas[b] += observed[i].betas[b] / T;
  }
  for (int i = 0; i < T; ++i) {
    auto f = std::make_unique<FrameState>();
    f->observed = HandBlocks::FromParams(observed[i]);
    f->blocks = f->observed;
    f->blocks.betas = betas;
    f->correspondence_weight = o.correspondence_weight;
    f->correspondences =
        SelectCorrespondences(fields[i], o.contact_threshold, o.max_correspondences,
                              template_scene_, model.data().faces, &f->correspondence_weight);
    result.num_correspondences += static_cast<int>(f->correspondences.size());
    std::vector<int> tracked;
    for (const Correspondence& c : f->correspondences) {
      tracked.insert(tracked.end(), c.vertices.begin(), c.vertices.end());
    }
    std::vector<int> candidates;
    if (penetration) {
      candidates =
          PenetrationCandidates(model.Pose(observed[i]).vertices, *object, o.penetration_margin_m);
    }
    tracked.insert(tracked.end(), candidates.begin(), candidates.end());
    f->kinematics = std::make_unique<HandKinematics>(skinning_, tracked, acceleration);
    if (!candidates.empty()) {
      std::vector<int> slots;
      for (int v : candidates) slots.push_back(f->kinematics->slot(v));
      f->penetration = std::make_unique<PenetrationTracker>(
          *object, std::move(slots), static_cast<float>(o.penetration_margin_m));
    }
    f->callback = std::make_unique<HandEvaluationCallback>(&f->blocks, f->kinematics.get(),
                                                           f->penetration.get());
    frames.push_back(std::move(f));
  }

  const std::vector<FrameRange> windows =
      o.window == 0 ? std::vector<FrameRange>{{0, T}} : SlidingWindows(T, o.window, o.stride);
  const HandBlocks zero;
  bool usable = true;
  int committed = 0;  // Frames [0, committed) are solved.
  for (size_t w = 0; w < windows.size() && usable; ++w) {
    // The window's new frames, and the solved frames before them that the smoothness and
    // acceleration terms reach (the overlap, and at least the two frames before).
    const int first_new = committed;
    const int last = windows[w].end();
    const int first = std::max(0, std::min(windows[w].start, first_new - 2));
    std::vector<FrameState*> variable, fixed;
    for (int i = first; i < last; ++i)
      (i < first_new ? fixed : variable).push_back(frames[i].get());
    if (variable.empty()) continue;
    std::array<double, kNumBetas> window_betas = variable.front()->blocks.betas;
    SequenceCallback callback(variable, fixed, window_betas.data());
    ceres::Problem::Options problem_options;
    problem_options.evaluation_callback = &callback;
    ceres::Problem problem(problem_options);
    const auto betas_of = [&](int i) {
      return i < first_new ? frames[i]->blocks.betas.data() : window_betas.data();
    };

    for (int i = first_new; i < last; ++i) {
      FrameState& f = *frames[i];
      double* global = f.blocks.global.data();
      double* articulation = f.blocks.articulation.data();
      double* trans = f.blocks.trans.data();
      for (const Correspondence& c : f.correspondences) {
        problem.AddResidualBlock(
            new CorrespondenceCost(f.kinematics.get(), c.vertices, c.barycentric, c.target,
                                   f.correspondence_weight),
            nullptr, global, articulation, window_betas.data(), trans);
      }
      if (f.penetration) {
        problem.AddResidualBlock(
            new PenetrationCost(f.kinematics.get(), f.penetration.get(), o.penetration_weight),
            nullptr, global, articulation, window_betas.data(), trans);
      }
      if (o.prior_pose_weight > 0.0) {
        problem.AddResidualBlock(
            new BlockPriorCost(f.observed.global.data(), kGlobalBlockSize, o.prior_pose_weight),
            nullptr, global);
        problem.AddResidualBlock(new BlockPriorCost(f.observed.articulation.data(),
                                                    kArticulationBlockSize, o.prior_pose_weight),
                                 nullptr, articulation);
      }
      if (o.pose_norm_weight > 0.0) {
        problem.AddResidualBlock(new BlockPriorCost(zero.articulation.data(),
                                                    kArticulationBlockSize, o.pose_norm_weight),
                                 nullptr, articulation);
      }
      if (o.prior_trans_weight > 0.0) {
        problem.AddResidualBlock(
            new BlockPriorCost(f.observed.trans.data(), kTransBlockSize, o.prior_trans_weight),
            nullptr, trans);
      }
      if (i >= 1 && i - 1 >= first && o.smoothness_weight > 0.0) {
        FrameState& p = *frames[i - 1];
        problem.AddResidualBlock(new BlockDifferenceCost(kGlobalBlockSize, o.smoothness_weight),
                                 nullptr, p.blocks.global.data(), global);
        problem.AddResidualBlock(
            new BlockDifferenceCost(kArticulationBlockSize, o.smoothness_weight), nullptr,
            p.blocks.articulation.data(), articulation);
      }
      if (i >= 2 && i - 2 >= first && acceleration) {
        std::vector<double*> blocks;
        std::vector<double*> shapes;
        std::array<int, 3> betas_block{};
        std::array<const HandKinematics*, 3> kinematics{};
        for (int k = 0; k < 3; ++k) {
          FrameState& g = *frames[i - 2 + k];
          blocks.push_back(g.blocks.global.data());
          blocks.push_back(g.blocks.articulation.data());
          blocks.push_back(g.blocks.trans.data());
          double* shape = betas_of(i - 2 + k);
          const auto it = std::find(shapes.begin(), shapes.end(), shape);
          betas_block[k] = static_cast<int>(it - shapes.begin());
          if (it == shapes.end()) shapes.push_back(shape);
          kinematics[k] = g.kinematics.get();
        }
        blocks.insert(blocks.end(), shapes.begin(), shapes.end());
        problem.AddResidualBlock(
            new TripleAccelerationCost(kinematics, betas_block, static_cast<int>(shapes.size()),
                                       o.acceleration_weight),
            nullptr, blocks);
      }
    }
    if (o.shape_weight > 0.0) {
      problem.AddResidualBlock(new BlockPriorCost(zero.betas.data(), kNumBetas, o.shape_weight),
                               nullptr, window_betas.data());
    }
    if (o.prior_shape_weight > 0.0) {
      problem.AddResidualBlock(new BlockPriorCost(betas.data(), kNumBetas, o.prior_shape_weight),
                               nullptr, window_betas.data());
    }
    for (FrameState* f : fixed) {
      for (double* block : {f->blocks.global.data(), f->blocks.articulation.data(),
                            f->blocks.trans.data(), f->blocks.betas.data()}) {
        if (problem.HasParameterBlock(block)) problem.SetParameterBlockConstant(block);
      }
    }

    ceres::Solver::Options solver_options;
    solver_options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    solver_options.num_threads = o.num_threads;
    solver_options.logging_type = ceres::SILENT;
    solver_options.function_tolerance = o.function_tolerance;
    solver_options.parameter_tolerance = o.parameter_tolerance;
    const auto set_constant = [&](double* block, bool constant) {
      if (!problem.HasParameterBlock(block)) return;
      if (constant) {
        problem.SetParameterBlockConstant(block);
      } else {
        problem.SetParameterBlockVariable(block);
      }
    };
    const auto solve = [&](int max_iterations, bool first_stage) {
      solver_options.max_num_iterations = max_iterations;
      callback.Invalidate();
      ceres::Solver::Summary summary;
      ceres::Solve(solver_options, &problem, &summary);
      result.iterations += summary.num_successful_steps + summary.num_unsuccessful_steps;
      result.message = summary.message;
      if (first_stage) result.initial_cost += 2.0 * summary.initial_cost;
      if (summary.termination_type == ceres::FAILURE ||
          summary.termination_type == ceres::USER_FAILURE) {
        usable = false;
      }
      return 2.0 * summary.final_cost;
    };
    // Stage 1: the wrists only. Stage 2: everything.
    for (FrameState* f : variable) set_constant(f->blocks.articulation.data(), true);
    set_constant(window_betas.data(), true);
    solve(o.rigid_max_iterations, /*first_stage=*/true);
    for (FrameState* f : variable) set_constant(f->blocks.articulation.data(), false);
    set_constant(window_betas.data(), !o.optimize_shape);
    if (usable) result.final_cost += solve(o.full_max_iterations, /*first_stage=*/false);
    for (FrameState* f : variable) f->blocks.betas = window_betas;
    committed = last;
    ++result.num_problems;
    if (progress) progress(static_cast<int>(w) + 1, static_cast<int>(windows.size()));
  }

  for (int i = 0; i < T && usable; ++i) {
    const HandParams p = frames[i]->blocks.ToParams();
    if (!AllFinite(p)) {
      usable = false;
      result.message = "non-finite parameters at frame " + std::to_string(i);
    }
  }
  if (usable) {
    for (int i = 0; i < T; ++i) {
      const HandParams fitted = frames[i]->blocks.ToParams();
      if (o.max_deviation_m > 0.0 &&
          1e-3 * MpjpeMm(model.Pose(fitted).keypoints, model.Pose(observed[i]).keypoints) >
              o.max_deviation_m) {
        ++result.num_rejected;
        continue;  // result.params[i] keeps the tracker's frame.
      }
      result.params[i] = fitted;
    }
  }
  result.usable = usable;
  result.time_ns = NanosSince(start);
  return result;
}

// --- The pipeline ----------------------------------------------------------------------------

namespace {

/// A sequence of one object in the frame the pipeline works in: mirrored for a left hand.
struct PreparedSequence {
  bool mirrored = false;
  Mesh mesh;
  SurfaceSamples samples;
  /// Each frame's object frame (object_frame.h).
  std::vector<ObjectFrame> frames;
  /// The tracked hands in the object's frame, right hands.
  std::vector<HandParams> observed;
};

PreparedSequence Prepare(const HandModel& model, const Mesh& object, const SurfaceSamples& samples,
                         const std::vector<TrackedFrame>& frames) {
  if (frames.empty()) throw std::invalid_argument("offline refinement: no frames");
  Mesh prepared = object;
  if (PrepareObjectMesh(prepared, "offline refinement: the object").changed()) {
    throw std::invalid_argument(
        "offline refinement: the object's mesh needs a repair (reversed faces, holes or duplicated "
        "faces); pass it through PrepareObjectMesh before drawing its samples");
  }
  if (samples.size() == 0) throw std::invalid_argument("offline refinement: no object samples");
  PreparedSequence s;
  const ObjectFrame first(frames.front().hand.side, frames.front().T_world_object);
  s.mirrored = first.mirrored();
  s.mesh = first.ObjectMesh(object);
  s.samples = first.ObjectSamples(samples);
  for (size_t i = 0; i < frames.size(); ++i) {
    if ((frames[i].hand.side == Side::kLeft) != s.mirrored) {
      throw std::invalid_argument("offline refinement: frame " + std::to_string(i) +
                                  " changes the hand's side; split the sequence");
    }
    s.frames.emplace_back(frames[i].hand.side, frames[i].T_world_object);
    s.observed.push_back(s.frames.back().HandToObject(model, frames[i].hand));
  }
  return s;
}

/// `options`, or `std::invalid_argument` with the first rule it breaks.
const OfflineOptions& Validated(const OfflineOptions& options) {
  if (Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  return options;
}

/// The right hands `params` of the object's frame back in the world frame and the side.
std::vector<HandParams> ToWorld(const HandModel& model, const PreparedSequence& s,
                                const std::vector<HandParams>& params) {
  std::vector<HandParams> out;
  for (size_t i = 0; i < params.size(); ++i) {
    out.push_back(s.frames[i].HandToWorld(model, params[i]));
  }
  return out;
}

/// The frames of `fields` in `r`.
std::vector<FieldFrame> FramesIn(const std::vector<FieldFrame>& fields, const FrameRange& r) {
  return {fields.begin() + r.start, fields.begin() + r.end()};
}

/// `denoise` run on each of `windows` over `num_frames` frames, each reported to `progress` as a
/// unit of the network stage, and the outputs blended as `blend` says.
std::vector<DenoisedField> DenoiseWindows(
    const std::vector<FrameRange>& windows, int num_frames, WindowBlend blend,
    const std::function<std::vector<DenoisedField>(const FrameRange&)>& denoise,
    const OfflineProgress& progress) {
  std::vector<std::vector<DenoisedField>> outputs;
  for (size_t w = 0; w < windows.size(); ++w) {
    outputs.push_back(denoise(windows[w]));
    if (progress) {
      progress(OfflineStage::kNetwork, static_cast<int>(w) + 1, static_cast<int>(windows.size()));
    }
  }
  return BlendWindows(windows, outputs, num_frames, blend);
}

}  // namespace

/// One side's hand model, with its fitter and the map of its `y` to the network's template.
struct OfflineRefiner::HandState {
  HandState(const HandModel& hand, const RayDevice& device, const SequenceFitOptions& fit,
            const NetworkOptions& network, const HandSet& hands)
      : model(hand),
        fitter(hand, device, fit),
        to_network(NetworkTemplateMap(device, network, hand, hands)) {}

  const HandModel& model;
  SequenceFitter fitter;
  TemplateMap to_network;
};

OfflineRefiner::OfflineRefiner(const HandSet& hands, const RayDevice& device,
                               const OfflineOptions& options)
    : hands_(hands),
      device_(device),
      options_(Validated(options)),
      denoiser_(options.weights, options.denoiser),
      first_pass_objects_(device) {
  HandFor(Side::kRight);  // Checks the weights against the hand at once.
  if (options_.first_pass) first_pass_models_ = RefinerModels::Load(options_.first_pass->refiner);
}

std::vector<HandParams> OfflineRefiner::FirstPass(const Mesh& object,
                                                  const std::vector<TrackedFrame>& frames,
                                                  const OfflineProgress& progress) {
  const FirstPassOptions& o = *options_.first_pass;
  for (size_t i = 1; i < frames.size(); ++i) {
    if (frames[i].t_ns <= frames[i - 1].t_ns) {
      throw std::invalid_argument(
          "offline refinement: frame " + std::to_string(i) + "'s capture time (" +
          std::to_string(frames[i].t_ns) + " ns) does not follow frame " + std::to_string(i - 1) +
          "'s (" + std::to_string(frames[i - 1].t_ns) +
          " ns); the first pass needs increasing times (TrackedFrame::t_ns)");
    }
  }
  const std::string id = "offline";
  first_pass_objects_.Add(id, object, o.num_points, o.sample_seed);
  Refiner refiner(hands_, device_, first_pass_objects_, o.refiner, first_pass_models_);
  std::vector<HandParams> hands;
  hands.reserve(frames.size());
  const auto keep = [&](const std::vector<RefinedFrame>& out) {
    for (const RefinedFrame& r : out) hands.push_back(r.hand);
  };
  for (size_t i = 0; i < frames.size(); ++i) {
    StreamFrame f;
    f.seq = i;
    f.t_ns = frames[i].t_ns;
    f.hand = frames[i].hand;
    f.object_id = id;
    f.T_world_object = frames[i].T_world_object;
    keep(refiner.Push(f));
    if (progress)
      progress(OfflineStage::kFirstPass, static_cast<int>(i) + 1, static_cast<int>(frames.size()));
  }
  keep(refiner.Flush());
  return hands;
}

OfflineRefiner::HandState& OfflineRefiner::HandFor(Side side) {
  const int i = side == Side::kLeft && hands_.has_left_model() ? 1 : 0;
  if (!hand_state_[i]) {
    hand_state_[i] = std::make_unique<HandState>(hands_.For(side), device_, options_.fit,
                                                 denoiser_.network(), hands_);
  }
  return *hand_state_[i];
}

OfflineRefiner::~OfflineRefiner() = default;

OfflineResult OfflineRefiner::Run(const Mesh& object, const SurfaceSamples& samples,
                                  const std::vector<TrackedFrame>& frames,
                                  const OfflineProgress& progress) {
  const Clock::time_point start = Clock::now();
  HandState& hand = HandFor(frames.empty() ? Side::kRight : frames.front().hand.side);
  const HandModel& model = hand.model;
  OfflineResult result;
  PreparedSequence s = Prepare(model, object, samples, frames);
  const int T = static_cast<int>(frames.size());

  Clock::time_point stage = Clock::now();
  if (options_.first_pass) {
    result.first_pass = FirstPass(object, frames, progress);
    for (int i = 0; i < T; ++i) {
      s.observed[i] = s.frames[i].HandToObject(model, result.first_pass[i]);
    }
    result.times.first_pass_ns = NanosSince(stage);
  }

  stage = Clock::now();
  FieldComputer computer(device_, s.mesh, model.data().faces, model.data().v_template,
                         options_.field);
  std::vector<FieldFrame> fields;
  for (int i = 0; i < T; ++i) {
    fields.push_back(
        computer.Compute(s.samples.points, s.samples.normals, model.Pose(s.observed[i]).vertices));
    if (progress) progress(OfflineStage::kField, i + 1, T);
  }
  result.times.field_ns = NanosSince(stage);

  stage = Clock::now();
  if (options_.denoise) {
    for (FieldFrame& f : fields) CarryToNetwork(hand.to_network, f);
    const ObjectGeometry geometry =
        ObjectGeometry::FromSamples(s.mesh, s.samples, s.samples.size());
    result.windows = SlidingWindows(T, options_.window, options_.stride);
    result.denoised = DenoiseWindows(
        result.windows, T, options_.blend,
        [&](const FrameRange& r) { return denoiser_.Run(geometry, FramesIn(fields, r)); },
        progress);
    for (DenoisedField& d : result.denoised) CarryFromNetwork(hand.to_network, 0.0f, d);
  } else {
    for (const FieldFrame& f : fields) result.denoised.push_back(DenoisedField::FromField(f));
  }
  result.times.network_ns = NanosSince(stage);

  stage = Clock::now();
  std::vector<PredictedField> predicted;
  for (const DenoisedField& d : result.denoised) predicted.push_back(ToPredicted(s.samples, d));
  result.fit =
      hand.fitter.Fit(predicted, s.observed, &computer.object_scene(), [&](int done, int n) {
        if (progress) progress(OfflineStage::kFit, done, n);
      });
  result.times.fit_ns = NanosSince(stage);
  if (result.fit.usable) {
    result.hands = ToWorld(model, s, result.fit.params);
  } else if (options_.first_pass) {
    result.hands = result.first_pass;
  } else {
    for (const TrackedFrame& f : frames) result.hands.push_back(f.hand);
  }
  result.times.total_ns = NanosSince(start);
  return result;
}

TransferResult OfflineRefiner::Transfer(const Mesh& source, const SurfaceSamples& source_samples,
                                        const std::vector<TrackedFrame>& frames, const Mesh& target,
                                        const SurfaceSamples& target_samples,
                                        const OfflineProgress& progress) {
  const Clock::time_point start = Clock::now();
  HandState& hand = HandFor(frames.empty() ? Side::kRight : frames.front().hand.side);
  const HandModel& model = hand.model;
  const PreparedSequence s = Prepare(model, source, source_samples, frames);
  // The target in the same (possibly mirrored) frame; its poses are the source's.
  const PreparedSequence t = Prepare(model, target, target_samples, frames);
  const int T = static_cast<int>(frames.size());
  TransferResult result;

  Clock::time_point stage = Clock::now();
  FieldComputer source_computer(device_, s.mesh, model.data().faces, model.data().v_template,
                                options_.field);
  FieldComputer target_computer(device_, t.mesh, model.data().faces, model.data().v_template,
                                options_.field);
  // The source's fields, which the network encodes, and the same hands' fields on the target,
  // which a model with `decoder_reads_input` reads at its queries.
  std::vector<FieldFrame> fields, target_fields;
  for (int i = 0; i < T; ++i) {
    fields.push_back(source_computer.Compute(s.samples.points, s.samples.normals,
                                             model.Pose(s.observed[i]).vertices));
    target_fields.push_back(target_computer.Compute(t.samples.points, t.samples.normals,
                                                    model.Pose(t.observed[i]).vertices));
    CarryToNetwork(hand.to_network, fields.back());
    CarryToNetwork(hand.to_network, target_fields.back());
    if (progress) progress(OfflineStage::kField, i + 1, T);
  }
  result.times.field_ns = NanosSince(stage);

  stage = Clock::now();
  const ObjectGeometry source_geometry =
      ObjectGeometry::FromSamples(s.mesh, s.samples, s.samples.size());
  const ObjectGeometry target_geometry =
      ObjectGeometry::FromSamples(t.mesh, t.samples, t.samples.size());
  result.windows = SlidingWindows(T, options_.window, options_.stride);
  result.decoded = DenoiseWindows(
      result.windows, T, options_.blend,
      [&](const FrameRange& r) {
        return denoiser_.Run(source_geometry, FramesIn(fields, r), target_geometry,
                             FramesIn(target_fields, r));
      },
      progress);
  for (DenoisedField& d : result.decoded) CarryFromNetwork(hand.to_network, 0.0f, d);
  result.times.network_ns = NanosSince(stage);

  stage = Clock::now();
  std::vector<PredictedField> predicted;
  for (const DenoisedField& d : result.decoded) predicted.push_back(ToPredicted(t.samples, d));
  result.fit =
      hand.fitter.Fit(predicted, s.observed, &target_computer.object_scene(), [&](int done, int n) {
        if (progress) progress(OfflineStage::kFit, done, n);
      });
  result.times.fit_ns = NanosSince(stage);
  for (int i = 0; i < T; ++i) {
    result.fitted.push_back(target_computer.Compute(t.samples.points, t.samples.normals,
                                                    model.Pose(result.fit.params[i]).vertices));
  }
  if (result.fit.usable) {
    result.hands = ToWorld(model, t, result.fit.params);
  } else {
    for (const TrackedFrame& f : frames) result.hands.push_back(f.hand);
  }
  result.times.total_ns = NanosSince(start);
  return result;
}

OfflineResult RefineOffline(const HandSet& hands, const RayDevice& device, const Mesh& object,
                            const SurfaceSamples& samples, const std::vector<TrackedFrame>& frames,
                            const OfflineOptions& options, const OfflineProgress& progress) {
  return OfflineRefiner(hands, device, options).Run(object, samples, frames, progress);
}

TransferResult TransferGrasp(const HandSet& hands, const RayDevice& device, const Mesh& source,
                             const SurfaceSamples& source_samples,
                             const std::vector<TrackedFrame>& frames, const Mesh& target,
                             const SurfaceSamples& target_samples, const OfflineOptions& options,
                             const OfflineProgress& progress) {
  return OfflineRefiner(hands, device, options)
      .Transfer(source, source_samples, frames, target, target_samples, progress);
}

}  // namespace toch::filter
