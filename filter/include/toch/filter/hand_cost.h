#pragma once

/// The building blocks of the hand fitter (fitter.h): MANO's skinning with analytic Jacobians for
/// the few vertices a fit needs, and the Ceres cost functions of TOCH's fitting energy (Zhou et
/// al., ECCV 2022, Eq. 6–8) plus a penetration penalty.
///
/// **Parameter blocks.** Every cost function of the hand takes the same four blocks, in this order
/// (`HandBlocks`):
///
///   0. `global`        3  axis-angle of the wrist, radians (`pose[0..3)`),
///   1. `articulation` 45  axis-angles of the 15 finger joints, radians (`pose[3..48)`),
///   2. `betas`        10  shape coefficients,
///   3. `trans`         3  translation, metres.
///
/// The split lets the rigid stage hold `articulation` and `betas` constant.
///
/// **Derivatives.** With `R̄_k`, `c_k` the world rotation and position of joint `k` (without
/// `trans`), the posed vertex is `p_v = Σ_k w_vk (R̄_k s_v + t̄_k)`, `t̄_k = c_k − R̄_k J_k`,
/// `s_v` the shaped rest vertex. A change `δ` of joint `j`'s axis-angle `θ_j` rotates everything
/// below `j` about `c_j` by the world vector `Ω_j δ`, `Ω_j = R̄_parent(j) · J_l(θ_j)` (`J_l`
/// the left Jacobian of SO(3): `exp(θ + δ) ≈ exp([J_l(θ) δ]×) exp(θ)`), hence
///
///   ∂p_v/∂θ_j = −[X_vj − W_vj c_j]× Ω_j,   W_vj = Σ_{k ⊒ j} w_vk,   X_vj = Σ_{k ⊒ j} w_vk x_vk,
///
/// over the joints `k` at or below `j`, with `x_vk = R̄_k s_v + t̄_k`. The shape enters through
/// `s_v = v̄_v + S_v β` and the joints `J = J₀ + S_J β`:
///
///   ∂p_v/∂β = (Σ_k w_vk R̄_k) S_v + Σ_k w_vk ∂t̄_k/∂β,
///   ∂c_k/∂β = ∂c_parent/∂β + R̄_parent (S_J,k − S_J,parent),   ∂t̄_k/∂β = ∂c_k/∂β − R̄_k S_J,k.
///
/// Pose-corrective blend shapes, when the model has them, add `(Σ_k w_vk R̄_k) P_v ∂vec(R_j −
/// I)/∂θ_j`. Only the vertices the residuals use are skinned: `HandEvaluationCallback` poses the
/// joints and those vertices once per evaluation point, shared by all cost functions, and each
/// cost function forms the Jacobian of its own point from them (a few hundred flops), with no
/// autodiff and no pass over the whole mesh.
///
/// Everything is for a right hand (see fitter.h for left hands).

#include <ceres/cost_function.h>
#include <ceres/evaluation_callback.h>
#include <ceres/sized_cost_function.h>

#include <array>
#include <optional>
#include <vector>

#include "toch/core/hand_joints.h"
#include "toch/core/hand_model.h"
#include "toch/core/keypoint_order.h"
#include "toch/core/raycast.h"

namespace toch {

inline constexpr int kGlobalBlockSize = 3;
inline constexpr int kArticulationBlockSize = kNumPose - kGlobalBlockSize;
inline constexpr int kTransBlockSize = 3;
/// Columns of a point's Jacobian: the 48 pose values, then the 10 betas (`trans` adds identity).
inline constexpr int kPointJacobianCols = kNumPose + kNumBetas;

/// `∂p/∂(pose, betas)` of one point, `3 x 58`, row-major.
using PointJacobian = Eigen::Matrix<double, 3, kPointJacobianCols, Eigen::RowMajor>;

/// The hand's parameters as the four Ceres parameter blocks (see the file comment).
struct HandBlocks {
  std::array<double, kGlobalBlockSize> global{};
  std::array<double, kArticulationBlockSize> articulation{};
  std::array<double, kNumBetas> betas{};
  std::array<double, kTransBlockSize> trans{};

  /// The blocks of `params` (its side is dropped).
  static HandBlocks FromParams(const HandParams& params);
  /// Right-hand parameters holding these blocks.
  HandParams ToParams() const;
};

/// The constants of a hand model that skinning with Jacobians needs, derived once: sparse
/// skinning weights, the rest joints `J₀ = J_reg v̄` and their shape directions `S_J = J_reg S`,
/// the kinematic chains and the sparse fingertip regressor.
class SkinningModel {
 public:
  /// Precondition: `model` outlives this object.
  explicit SkinningModel(const HandModel& model);

  struct Influence {
    int joint;
    double weight;
  };

  const HandModel& model() const { return *model_; }
  int num_vertices() const { return model_->num_vertices(); }
  /// The joints with a nonzero weight on `vertex`.
  const std::vector<Influence>& influences(int vertex) const { return influences_[vertex]; }
  /// Joint `k`, its parent, and so on up to the wrist.
  const std::vector<int>& chain(int joint) const { return chains_[joint]; }
  /// Rest joint `k` at zero shape, metres.
  const Vec3d& rest_joint(int joint) const { return rest_joints_[joint]; }
  /// `∂J_k/∂β`, `3 x 10`.
  const Eigen::Matrix<double, 3, kNumBetas>& joint_shape_dirs(int joint) const {
    return joint_shape_dirs_[joint];
  }
  /// The vertices and weights of fingertip `i` (thumb, index, middle, ring, pinky).
  const std::vector<std::pair<int, double>>& tip_weights(int tip) const { return tips_[tip]; }
  /// Every vertex that some fingertip reads.
  std::vector<int> TipVertices() const;

  /// The 21 keypoints of right-hand `params` (as `HandModel::Pose`, skinning only the fingertips'
  /// vertices). Precondition: `params.side` is right.
  Keypoints ComputeKeypoints(const HandParams& params) const;

 private:
  const HandModel* model_;
  std::vector<std::vector<Influence>> influences_;
  std::array<std::vector<int>, kNumJoints> chains_;
  std::array<Vec3d, kNumJoints> rest_joints_;
  std::array<Eigen::Matrix<double, 3, kNumBetas>, kNumJoints> joint_shape_dirs_;
  std::array<std::vector<std::pair<int, double>>, 5> tips_;
};

/// A tracked vertex and its coefficient in a linear combination of vertices.
struct WeightedSlot {
  int slot;
  double weight;
};

/// Forward kinematics of one hand for a fixed set of tracked vertices, and optionally the 21
/// keypoints, with analytic Jacobians (see the file comment). Positions exclude `trans`.
///
/// `Update` poses the joints and the tracked vertices once per evaluation point; the Jacobian of
/// a point is then computed by the cost function that reads it (`Jacobian`), directly for its
/// combination of vertices: for a point `Σ_i a_i p_{v_i}` the rotation columns need
/// `Σ_i a_i (X_{v_i j} − W_{v_i j} c_j)` only, so a triangle costs little more than a vertex, and
/// no per-vertex Jacobians are stored.
class HandKinematics {
 public:
  /// Precondition: `model` outlives this object; vertex indices are in range. A vertex listed
  /// twice gets one slot. `keypoints` also tracks the fingertips' vertices.
  HandKinematics(const SkinningModel& model, const std::vector<int>& vertices, bool keypoints);

  /// The slot of `vertex`, or -1 when it is not tracked.
  int slot(int vertex) const { return slot_of_vertex_[vertex]; }
  int num_slots() const { return static_cast<int>(vertices_.size()); }

  /// Poses the joints, the tracked vertices and the keypoints at `blocks`, ignoring
  /// `blocks.trans`.
  void Update(const HandBlocks& blocks);

  /// Posed position of a slot's vertex without `trans`, metres. Precondition: `Update` was
  /// called.
  const Vec3d& position(int slot) const { return positions_[slot]; }
  /// `∂(Σ_i a_i p_{v_i})/∂(pose, betas)` for the `count` terms `(slot_i, a_i)`, into `J`.
  /// Precondition: `Update` was called.
  void Jacobian(const WeightedSlot* terms, int count, PointJacobian* J) const;

  /// Keypoint `k` without `trans`, metres; the keypoint is `keypoint(k) + keypoint_trans_gain(k)
  /// · trans`. Precondition: constructed with `keypoints`; `Update` was called.
  const Vec3d& keypoint(int k) const { return keypoints_[k]; }
  /// `∂keypoint(k)/∂(pose, betas)`, into `J`. Precondition: as `keypoint`.
  void KeypointJacobian(int k, PointJacobian* J) const;
  /// 1 for the joints, the fingertip regressor's row sum for the tips.
  double keypoint_trans_gain(int k) const { return keypoint_trans_gains_[k]; }

 private:
  const SkinningModel* model_;
  bool with_keypoints_;
  std::vector<int> vertices_;
  std::vector<int> slot_of_vertex_;
  std::vector<Vec3d> shaped_;
  std::vector<Vec3d> positions_;
  std::array<std::vector<WeightedSlot>, kNumKeypoints - kNumJoints> tip_terms_;

  std::array<Eigen::Matrix3d, kNumJoints> local_rotations_;
  std::array<Eigen::Matrix3d, kNumJoints> world_rotations_;
  std::array<Eigen::Matrix3d, kNumJoints> axes_;  // Ω_j
  std::array<Vec3d, kNumJoints> joint_positions_;
  std::array<Vec3d, kNumJoints> offsets_;  // t̄_k
  std::array<Eigen::Matrix<double, 3, kNumBetas>, kNumJoints> joint_position_shape_;
  std::array<Eigen::Matrix<double, 3, kNumBetas>, kNumJoints> offset_shape_;
  /// With pose correctives: the 135 features `vec(R_k − I)` and, per joint, `∂vec(R_k)/∂θ_k`.
  Eigen::VectorXd pose_features_;
  std::array<Eigen::Matrix<double, 9, 3>, kNumJoints> feature_jacobians_;
  Eigen::Matrix<double, kNumBetas, 1> betas_;

  std::array<Vec3d, kNumKeypoints> keypoints_;
  std::array<double, kNumKeypoints> keypoint_trans_gains_{};
};

/// `scene.Closest(point)`, searched first within `first_radius` (metres) and only then
/// everywhere: a point query's cost grows with its radius, and the points the fitter projects
/// (predicted template points, penetrating vertices) are usually close to the surface.
std::optional<ClosestPoint> ClosestNear(const RayScene& scene, const Vec3f& point,
                                        float first_radius);

/// The hand vertices among `vertices` (posed, in the object's frame) that lie inside `object` or
/// within `margin` (metres) of its surface: the penetration candidates of a solve. Vertices
/// farther than `margin` from the object's bounding box are skipped without a query.
/// Precondition: `object` is closed.
std::vector<int> PenetrationCandidates(const Points3f& vertices, const RayScene& object,
                                       double margin);

/// How the solver sees the surface just outside the object (`PenetrationTracker`).
struct NearSurfaceOptions {
  /// Outside candidates within this distance of the surface get a model row, metres; 0 turns
  /// it off.
  float distance_m = 0.0f;
  /// Its curvature relative to the penetration weight: the row is `√scale` times a penetrating
  /// vertex's (>= 0).
  double scale = 0.0;
};

/// The penetration of tracked candidate vertices into a closed object, refreshed at each
/// evaluation. A vertex `p` (with `trans`) inside the object (`RayScene::Contains`) has the depth
///
///   δ(p) = min_{x ∈ ∂O} ‖p − x‖ = ‖p − q‖,   q the closest surface point,
///
/// the unsigned distance to the surface, as `ComputePenetrationDepth` (metrics.h) measures it;
/// outside, `δ = 0`. Its gradient is `∂δ/∂p = (p − q)/‖p − q‖`: the closest point moves
/// tangentially, so `q` is held fixed, which is exact wherever the closest feature is unique.
/// When `q` lies inside a face (the usual case) both are taken from the face's plane in double
/// precision, `δ = n·(a − p)` and `∂δ/∂p = −n` (`n` its outward unit normal, `a` a vertex), so
/// that the float rounding of `q` cannot tilt the gradient. The penalty `δ²` is thus linearised
/// afresh at every evaluation of the solver, and is continuous across the surface.
///
/// **Near the surface, outside.** `δ²` is flat outside, so a Gauss-Newton model built from its
/// derivative cannot see a vertex just outside the surface until a step has pushed it in; the
/// step is then rejected and the solver retries with a shorter one, and a contact frame spent
/// most of its iterations so. With `NearSurfaceOptions`, an outside candidate within
/// `distance_m` of the surface keeps `δ = 0` but reports the row `−√scale · n` (the outward
/// direction, scaled) as its `gradient`: the model then resists a step that moves the vertex
/// along the normal. The residual stays zero, so the energy, its gradient `Jᵀr` and thus its
/// minima are unchanged; only the model's curvature grows (it stays positive semi-definite).
/// These rows cost a closest-point query each and are computed only where the solver asks for
/// Jacobians (`UpdateNearSurface`).
class PenetrationTracker {
 public:
  /// Precondition: `object` is closed and outward-oriented and outlives this object; each
  /// candidate is a slot of the kinematics passed to `Update`. `search_radius` (metres) is where
  /// the closest point is sought first (`ClosestNear`): the depth expected of a vertex.
  PenetrationTracker(const RayScene& object, std::vector<int> candidate_slots, float search_radius,
                     const NearSurfaceOptions& near_surface = {});

  /// Recomputes every candidate's depth at the posed positions of `kinematics` plus `trans`; the
  /// gradients of the outside candidates are zero until `UpdateNearSurface`.
  void Update(const HandKinematics& kinematics, const std::array<double, 3>& trans);
  /// Sets the near-surface rows of the outside candidates at the same positions. Precondition:
  /// `Update` was called with them.
  void UpdateNearSurface(const HandKinematics& kinematics, const std::array<double, 3>& trans);
  bool has_near_surface() const { return near_surface_.distance_m > 0.0f; }

  int size() const { return static_cast<int>(slots_.size()); }
  int slot(int i) const { return slots_[i]; }
  /// Depth of candidate `i`, metres; 0 outside.
  double depth(int i) const { return depths_[i]; }
  /// The Jacobian row of candidate `i` with respect to its position: `∂δ/∂p` (unit) inside, the
  /// near-surface row or zero outside.
  const Vec3d& gradient(int i) const { return gradients_[i]; }
  int num_penetrating() const;

 private:
  const RayScene* object_;
  float search_radius_;
  NearSurfaceOptions near_surface_;
  std::vector<int> slots_;
  std::vector<double> depths_;
  std::vector<Vec3d> gradients_;
};

/// Shares per-evaluation work among the cost functions: before Ceres evaluates at a new point,
/// poses the joints and the tracked vertices and refreshes the penetration (its near-surface rows
/// only where Jacobians are evaluated). It reads the user's parameter blocks, which Ceres fills
/// with the point to evaluate.
class HandEvaluationCallback : public ceres::EvaluationCallback {
 public:
  /// `penetration` may be null. Precondition: all outlive this object.
  HandEvaluationCallback(const HandBlocks* blocks, HandKinematics* kinematics,
                         PenetrationTracker* penetration);

  void PrepareForEvaluation(bool evaluate_jacobians, bool new_evaluation_point) override;
  /// Forgets the cached state: call it after changing the blocks outside of Ceres.
  void Invalidate() { valid_ = near_surface_valid_ = false; }

 private:
  const HandBlocks* blocks_;
  HandKinematics* kinematics_;
  PenetrationTracker* penetration_;
  bool valid_ = false;
  bool near_surface_valid_ = false;
};

/// TOCH's correspondence term (Eq. 7) for one object point: the posed hand point at barycentric
/// coordinates `b` on the triangle `(v₀, v₁, v₂)` (`Proj_Y` of the predicted `ŷ`) should reach the
/// target `ŷ_obj = o + d̂ n`:
///
///   r = √w (Σ_i b_i p_{v_i} + trans − ŷ_obj),   3 residuals in metres.
///
/// Blocks: `HandBlocks`. Precondition: the three vertices are tracked by `kinematics`.
class CorrespondenceCost
    : public ceres::SizedCostFunction<3, kGlobalBlockSize, kArticulationBlockSize, kNumBetas,
                                      kTransBlockSize> {
 public:
  CorrespondenceCost(const HandKinematics* kinematics, const std::array<int, 3>& vertices,
                     const Vec3d& barycentric, const Vec3d& target, double weight);

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  const HandKinematics* kinematics_;
  std::array<int, 3> slots_;
  Vec3d barycentric_;
  Vec3d target_;
  double sqrt_weight_;
};

/// The penetration penalty, one residual per candidate: `r_i = √w δ(p_i)` (see
/// `PenetrationTracker`), metres; zero for candidates outside the object. Its Jacobian row is
/// `√w · gradient(i) · ∂p_i/∂x`: for an outside candidate, zero or its near-surface row. Blocks:
/// `HandBlocks`.
class PenetrationCost : public ceres::CostFunction {
 public:
  PenetrationCost(const HandKinematics* kinematics, const PenetrationTracker* penetration,
                  double weight);

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  const HandKinematics* kinematics_;
  const PenetrationTracker* penetration_;
  double sqrt_weight_;
};

/// A weight for each of the 21 keypoints.
using KeypointWeights = KeypointValues;

/// A pull of the 21 keypoints toward targets, each with its own weight:
/// `r_k = √w_k (p_k − x_k)`, 63 residuals in metres. Two terms take this form:
///
/// - TOCH's joint-acceleration term (Eq. 8, `w₄`), with the extrapolation of the two previous
///   frames `x_k = 2 p_k^{t−1} − p_k^{t−2}` and one weight for all (`AccelerationTargets`);
/// - the keypoint fit's data term (keypoint_fitter.h), with the observed keypoints and their
///   confidences.
///
/// Blocks: `HandBlocks`. Precondition: `kinematics` was constructed with keypoints; every
/// weight is >= 0.
class KeypointTargetCost
    : public ceres::SizedCostFunction<3 * kNumKeypoints, kGlobalBlockSize, kArticulationBlockSize,
                                      kNumBetas, kTransBlockSize> {
 public:
  KeypointTargetCost(const HandKinematics* kinematics, const Keypoints& targets,
                     const KeypointWeights& weights);

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  const HandKinematics* kinematics_;
  Keypoints targets_;
  KeypointWeights sqrt_weights_;
};

/// A pull of every tracked vertex toward its target, one weight for all:
/// `r_v = √w (p_v + trans − x_v)`, 3 residuals per vertex, metres: the vertex fit's data term
/// (keypoint_fitter.h), the dense counterpart of `KeypointTargetCost`.
///
/// Blocks: `HandBlocks`. Precondition: `kinematics` tracks every vertex of `targets` (row `v` is
/// the target of model vertex `v`); `weight >= 0`.
class VertexTargetCost : public ceres::CostFunction {
 public:
  VertexTargetCost(const HandKinematics* kinematics, const Points3f& targets, double weight);

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  const HandKinematics* kinematics_;
  std::vector<Vec3d> targets_;
  std::vector<int> slots_;
  double sqrt_weight_;
};

/// The anatomical limits of the finger joints (core/hand_joints.h) as a penalty on the
/// articulation block. For joint `j` with flexion axis `f`, abduction axis `b` (made orthogonal to
/// `f`) and twist axis `t = f × b`, its axis-angle `θ_j` gives three residuals, radians:
///
///   r = [ √w_l · h(θ_j·f, flexion range),  √w_l · h(θ_j·b, abduction range),  √w_o · θ_j·t ]
///
/// with `h(x, [lo, hi]) = x − hi` above the range, `x − lo` below it, 0 within; the abduction
/// range of a joint other than a digit's base is [0, 0]. A joint within its limits and turning
/// only about its anatomical axes costs nothing. Blocks: the articulation (45). Weights > 0.
class JointLimitCost
    : public ceres::SizedCostFunction<3 * (kNumJoints - 1), kArticulationBlockSize> {
 public:
  JointLimitCost(const JointAxes& axes, double limit_weight, double off_axis_weight);

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  struct Joint {
    Vec3d flexion, abduction, twist;
    JointRange flexion_range, abduction_range;
  };
  std::array<Joint, kNumJoints - 1> joints_;
  double sqrt_limit_weight_;
  double sqrt_off_axis_weight_;
};

/// The same weight `weight` for every keypoint.
inline KeypointWeights UniformKeypointWeights(double weight) {
  KeypointWeights weights;
  weights.fill(weight);
  return weights;
}

/// The acceleration term's targets: `2 previous − before_previous`.
inline Keypoints AccelerationTargets(const Keypoints& previous, const Keypoints& before_previous) {
  return 2.0 * previous - before_previous;
}

/// A quadratic pull of one parameter block toward a target: `r = √w (x − x₀)`, in the block's
/// units. The regularisers (`x₀ = 0`), the pose smoothness (`x₀` the previous frame) and the prior
/// toward the tracker (`x₀` its observation) are all of this form, and so is their sum on one
/// block, which the fitter adds as one such cost.
class BlockPriorCost : public ceres::CostFunction {
 public:
  BlockPriorCost(const double* target, int size, double weight);

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  std::vector<double> target_;
  double sqrt_weight_;
};

}  // namespace toch
