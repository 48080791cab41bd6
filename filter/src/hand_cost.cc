#include "toch/filter/hand_cost.h"

#include <cmath>
#include <stdexcept>

namespace toch {
namespace {

constexpr int kNumTips = kNumKeypoints - kNumJoints;
constexpr int kNumPoseFeatures = 9 * (kNumJoints - 1);
/// Below this squared angle (rad²) the trigonometric ratios use their Taylor series: the
/// truncation error is below 1e-15 and the closed forms would cancel catastrophically.
constexpr double kSmallAngleSq = 1e-6;
/// Below this distance (metres) from the closest point of an edge or a vertex, the direction to it
/// is numerically meaningless and the closest face's normal gives the gradient instead.
constexpr double kMinDirectionDepth = 1e-9;

Eigen::Matrix3d Skew(const Vec3d& w) {
  Eigen::Matrix3d K;
  K << 0, -w.z(), w.y(), w.z(), 0, -w.x(), -w.y(), w.x(), 0;
  return K;
}

/// Rodrigues' formula `R = I + a K + b K²` and the left Jacobian `J_l = I + b K + c K²`, with
/// `a = sin t / t`, `b = (1 − cos t) / t²`, `c = (t − sin t) / t³`, `K = [θ]×`, `t = ‖θ‖`.
void RotationAndLeftJacobian(const Vec3d& theta, Eigen::Matrix3d* rotation,
                             Eigen::Matrix3d* left_jacobian) {
  const double t2 = theta.squaredNorm();
  double a, b, c;
  if (t2 < kSmallAngleSq) {
    a = 1.0 - t2 / 6.0 + t2 * t2 / 120.0;
    b = 0.5 - t2 / 24.0 + t2 * t2 / 720.0;
    c = 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0;
  } else {
    const double t = std::sqrt(t2);
    const double s = std::sin(t);
    a = s / t;
    b = (1.0 - std::cos(t)) / t2;
    c = (t - s) / (t2 * t);
  }
  const Eigen::Matrix3d K = Skew(theta);
  const Eigen::Matrix3d K2 = K * K;
  *rotation = Eigen::Matrix3d::Identity() + a * K + b * K2;
  *left_jacobian = Eigen::Matrix3d::Identity() + b * K + c * K2;
}

/// Copies a point Jacobian into Ceres' four row-major jacobian blocks of `rows` residuals starting
/// at residual `row`, scaled by `scale`; `trans_gain` multiplies the identity of `∂/∂trans`.
void WriteJacobian(const PointJacobian& J, double scale, double trans_gain, int row, int rows,
                   double** jacobians) {
  if (jacobians[0] != nullptr) {
    Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, kGlobalBlockSize, Eigen::RowMajor>> out(
        jacobians[0], rows, kGlobalBlockSize);
    out.middleRows<3>(row) = scale * J.leftCols<kGlobalBlockSize>();
  }
  if (jacobians[1] != nullptr) {
    Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, kArticulationBlockSize, Eigen::RowMajor>> out(
        jacobians[1], rows, kArticulationBlockSize);
    out.middleRows<3>(row) = scale * J.middleCols<kArticulationBlockSize>(kGlobalBlockSize);
  }
  if (jacobians[2] != nullptr) {
    Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, kNumBetas, Eigen::RowMajor>> out(
        jacobians[2], rows, kNumBetas);
    out.middleRows<3>(row) = scale * J.rightCols<kNumBetas>();
  }
  if (jacobians[3] != nullptr) {
    Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, kTransBlockSize, Eigen::RowMajor>> out(
        jacobians[3], rows, kTransBlockSize);
    out.middleRows<3>(row) = (scale * trans_gain) * Eigen::Matrix3d::Identity();
  }
}

}  // namespace

// --- HandBlocks ------------------------------------------------------------------------------

HandBlocks HandBlocks::FromParams(const HandParams& params) {
  HandBlocks blocks;
  std::copy(params.pose.begin(), params.pose.begin() + kGlobalBlockSize, blocks.global.begin());
  std::copy(params.pose.begin() + kGlobalBlockSize, params.pose.end(), blocks.articulation.begin());
  blocks.betas = params.betas;
  blocks.trans = params.trans;
  return blocks;
}

HandParams HandBlocks::ToParams() const {
  HandParams params;
  std::copy(global.begin(), global.end(), params.pose.begin());
  std::copy(articulation.begin(), articulation.end(), params.pose.begin() + kGlobalBlockSize);
  params.betas = betas;
  params.trans = trans;
  params.side = Side::kRight;
  return params;
}

// --- SkinningModel ---------------------------------------------------------------------------

SkinningModel::SkinningModel(const HandModel& model) : model_(&model) {
  const HandModelData& d = model.data();
  const int V = model.num_vertices();
  influences_.resize(V);
  for (int v = 0; v < V; ++v) {
    for (int k = 0; k < kNumJoints; ++k) {
      if (d.weights(v, k) != 0.0) influences_[v].push_back({k, d.weights(v, k)});
    }
  }
  for (int k = 0; k < kNumJoints; ++k) {
    for (int j = k; j >= 0; j = d.parents[j]) chains_[k].push_back(j);
    rest_joints_[k].setZero();
    joint_shape_dirs_[k].setZero();
    for (int v = 0; v < V; ++v) {
      const double r = d.joint_regressor(k, v);
      if (r == 0.0) continue;
      rest_joints_[k] += r * d.v_template.row(v).cast<double>().transpose();
      joint_shape_dirs_[k] += r * d.shapedirs.middleRows<3>(3 * v);
    }
  }
  for (int i = 0; i < kNumTips; ++i) {
    for (int v = 0; v < V; ++v) {
      if (d.tip_regressor(i, v) != 0.0) tips_[i].emplace_back(v, d.tip_regressor(i, v));
    }
  }
}

std::vector<int> SkinningModel::TipVertices() const {
  std::vector<int> vertices;
  for (const auto& tip : tips_) {
    for (const auto& [v, w] : tip) vertices.push_back(v);
  }
  return vertices;
}

Keypoints SkinningModel::ComputeKeypoints(const HandParams& params) const {
  if (params.side != Side::kRight) {
    throw std::invalid_argument("SkinningModel::ComputeKeypoints: a right hand is required");
  }
  HandKinematics kinematics(*this, {}, /*keypoints=*/true);
  kinematics.Update(HandBlocks::FromParams(params));
  Keypoints keypoints;
  const Vec3d trans(params.trans[0], params.trans[1], params.trans[2]);
  for (int k = 0; k < kNumKeypoints; ++k) {
    keypoints.row(k) =
        (kinematics.keypoint(k) + kinematics.keypoint_trans_gain(k) * trans).transpose();
  }
  return keypoints;
}

// --- HandKinematics --------------------------------------------------------------------------

HandKinematics::HandKinematics(const SkinningModel& model, const std::vector<int>& vertices,
                               bool keypoints)
    : model_(&model), with_keypoints_(keypoints), slot_of_vertex_(model.num_vertices(), -1) {
  const auto add = [&](int vertex) {
    if (slot_of_vertex_[vertex] < 0) {
      slot_of_vertex_[vertex] = static_cast<int>(vertices_.size());
      vertices_.push_back(vertex);
    }
  };
  for (int v : vertices) add(v);
  if (keypoints) {
    for (int v : model.TipVertices()) add(v);
    for (int i = 0; i < kNumTips; ++i) {
      for (const auto& [v, w] : model.tip_weights(i))
        tip_terms_[i].push_back({slot_of_vertex_[v], w});
    }
  }
  shaped_.resize(vertices_.size());
  positions_.resize(vertices_.size());
  if (model.model().data().posedirs.size() != 0) pose_features_.resize(kNumPoseFeatures);
  for (int k = 0; k < kNumKeypoints; ++k) {
    keypoint_trans_gains_[k] = 1.0;
    if (k >= kNumJoints) {
      keypoint_trans_gains_[k] = 0.0;
      for (const auto& [v, w] : model.tip_weights(k - kNumJoints)) keypoint_trans_gains_[k] += w;
    }
  }
}

void HandKinematics::Update(const HandBlocks& blocks) {
  const HandModelData& d = model_->model().data();
  betas_ = Eigen::Map<const Eigen::Matrix<double, kNumBetas, 1>>(blocks.betas.data());

  std::array<Vec3d, kNumJoints> J;
  std::array<Eigen::Matrix3d, kNumJoints> left_jacobians;
  for (int k = 0; k < kNumJoints; ++k) {
    J[k] = model_->rest_joint(k) + model_->joint_shape_dirs(k) * betas_;
    const double* theta = k == 0 ? blocks.global.data() : blocks.articulation.data() + 3 * (k - 1);
    RotationAndLeftJacobian(Vec3d(theta[0], theta[1], theta[2]), &local_rotations_[k],
                            &left_jacobians[k]);
    const int parent = d.parents[k];
    if (parent < 0) {
      world_rotations_[k] = local_rotations_[k];
      joint_positions_[k] = J[k];
      axes_[k] = left_jacobians[k];
      joint_position_shape_[k] = model_->joint_shape_dirs(k);
    } else {
      world_rotations_[k] = world_rotations_[parent] * local_rotations_[k];
      joint_positions_[k] =
          joint_positions_[parent] + world_rotations_[parent] * (J[k] - J[parent]);
      axes_[k] = world_rotations_[parent] * left_jacobians[k];
      joint_position_shape_[k] = joint_position_shape_[parent] +
                                 world_rotations_[parent] * (model_->joint_shape_dirs(k) -
                                                             model_->joint_shape_dirs(parent));
    }
    offsets_[k] = joint_positions_[k] - world_rotations_[k] * J[k];
    offset_shape_[k] = joint_position_shape_[k] - world_rotations_[k] * model_->joint_shape_dirs(k);
  }

  const bool correctives = pose_features_.size() != 0;
  if (correctives) {
    for (int k = 1; k < kNumJoints; ++k) {
      const Eigen::Matrix3d D = local_rotations_[k] - Eigen::Matrix3d::Identity();
      for (int a = 0; a < 3; ++a) {
        // ∂R_k/∂θ_ka = [J_l,k e_a]× R_k (the left perturbation of the file comment, locally).
        const Eigen::Matrix3d dR = Skew(left_jacobians[k].col(a)) * local_rotations_[k];
        for (int i = 0; i < 3; ++i) {
          for (int j = 0; j < 3; ++j) feature_jacobians_[k](3 * i + j, a) = dR(i, j);
        }
      }
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) pose_features_(9 * (k - 1) + 3 * i + j) = D(i, j);
      }
    }
  }

  for (size_t s = 0; s < vertices_.size(); ++s) {
    const int v = vertices_[s];
    Vec3d rest =
        d.v_template.row(v).cast<double>().transpose() + d.shapedirs.middleRows<3>(3 * v) * betas_;
    if (correctives) rest += d.posedirs.middleRows<3>(3 * v) * pose_features_;
    shaped_[s] = rest;
    Vec3d p = Vec3d::Zero();
    for (const auto& [k, w] : model_->influences(v)) {
      p += w * (world_rotations_[k] * rest + offsets_[k]);
    }
    positions_[s] = p;
  }

  if (with_keypoints_) {
    for (int k = 0; k < kNumJoints; ++k) keypoints_[k] = joint_positions_[k];
    for (int i = 0; i < kNumTips; ++i) {
      Vec3d tip = Vec3d::Zero();
      for (const WeightedSlot& t : tip_terms_[i]) tip += t.weight * positions_[t.slot];
      keypoints_[kNumJoints + i] = tip;
    }
  }
}

void HandKinematics::Jacobian(const WeightedSlot* terms, int count, PointJacobian* J) const {
  const HandModelData& d = model_->model().data();
  J->setZero();
  std::array<Vec3d, kNumJoints> X;
  std::array<double, kNumJoints> W{};
  std::array<bool, kNumJoints> touched{};
  for (auto& x : X) x.setZero();
  Eigen::Matrix<double, 3, kNumBetas> shape = Eigen::Matrix<double, 3, kNumBetas>::Zero();
  for (int t = 0; t < count; ++t) {
    const int s = terms[t].slot;
    const double a = terms[t].weight;
    const int v = vertices_[s];
    const Vec3d& rest = shaped_[s];
    Eigen::Matrix3d blended = Eigen::Matrix3d::Zero();
    for (const auto& [k, w] : model_->influences(v)) {
      const double aw = a * w;
      const Vec3d x = world_rotations_[k] * rest + offsets_[k];
      for (int j : model_->chain(k)) {
        X[j] += aw * x;
        W[j] += aw;
        touched[j] = true;
      }
      blended += w * world_rotations_[k];
      shape += aw * offset_shape_[k];
    }
    blended *= a;
    J->rightCols<kNumBetas>() += blended * d.shapedirs.middleRows<3>(3 * v);
    if (pose_features_.size() != 0) {
      // ∂p/∂θ_k += R̄_blend · P_v,k · ∂vec(R_k)/∂θ_k.
      const auto P = d.posedirs.middleRows<3>(3 * v);
      for (int k = 1; k < kNumJoints; ++k) {
        J->middleCols<3>(3 * k) += (blended * P.middleCols<9>(9 * (k - 1))) * feature_jacobians_[k];
      }
    }
  }
  for (int j = 0; j < kNumJoints; ++j) {
    if (!touched[j]) continue;
    J->middleCols<3>(3 * j) -= Skew(X[j] - W[j] * joint_positions_[j]) * axes_[j];
  }
  J->rightCols<kNumBetas>() += shape;
}

void HandKinematics::KeypointJacobian(int k, PointJacobian* J) const {
  if (k >= kNumJoints) {
    const auto& terms = tip_terms_[k - kNumJoints];
    Jacobian(terms.data(), static_cast<int>(terms.size()), J);
    return;
  }
  J->setZero();
  for (int j : model_->chain(k)) {
    if (j == k) continue;
    J->middleCols<3>(3 * j) = -Skew(joint_positions_[k] - joint_positions_[j]) * axes_[j];
  }
  J->rightCols<kNumBetas>() = joint_position_shape_[k];
}

// --- PenetrationTracker ----------------------------------------------------------------------

std::optional<ClosestPoint> ClosestNear(const RayScene& scene, const Vec3f& point,
                                        float first_radius) {
  if (auto near = scene.Closest(point, first_radius)) return near;
  return scene.Closest(point);
}

std::vector<int> PenetrationCandidates(const Points3f& vertices, const RayScene& object,
                                       double margin) {
  const float m = static_cast<float>(margin);
  const Eigen::AlignedBox3f& bounds = object.bounds();
  std::vector<int> candidates;
  for (int v = 0; v < vertices.rows(); ++v) {
    const Vec3f p = vertices.row(v).transpose();
    if (bounds.isEmpty() || bounds.exteriorDistance(p) > m) continue;
    if (object.Closest(p, m) || object.Contains(p)) candidates.push_back(v);
  }
  return candidates;
}

namespace {

/// Vertex `k` of `face`, in double precision.
Vec3d FaceVertex(const Mesh& mesh, int face, int k) {
  return mesh.vertices.row(mesh.faces(face, k)).cast<double>().transpose();
}

/// The unit outward normal of `face`, in double precision.
Vec3d FaceNormal(const Mesh& mesh, int face) {
  const Vec3d a = FaceVertex(mesh, face, 0);
  return (FaceVertex(mesh, face, 1) - a).cross(FaceVertex(mesh, face, 2) - a).normalized();
}

/// Whether the closest point lies inside its face, not on an edge or a vertex.
bool InsideFace(const ClosestPoint& closest) {
  return closest.u > 0.0f && closest.v > 0.0f && closest.u + closest.v < 1.0f;
}

}  // namespace

PenetrationTracker::PenetrationTracker(const RayScene& object, std::vector<int> candidate_slots,
                                       float search_radius, const NearSurfaceOptions& near_surface)
    : object_(&object),
      search_radius_(search_radius),
      near_surface_(near_surface),
      slots_(std::move(candidate_slots)),
      depths_(slots_.size(), 0.0),
      gradients_(slots_.size(), Vec3d::Zero()) {}

void PenetrationTracker::Update(const HandKinematics& kinematics,
                                const std::array<double, 3>& trans) {
  const Vec3d t(trans[0], trans[1], trans[2]);
  for (size_t i = 0; i < slots_.size(); ++i) {
    depths_[i] = 0.0;
    gradients_[i].setZero();
    const Vec3d p = kinematics.position(slots_[i]) + t;
    const Vec3f pf = p.cast<float>();
    if (!p.allFinite() || !object_->Contains(pf)) continue;
    const auto closest = ClosestNear(*object_, pf, search_radius_);
    if (!closest) continue;
    const Vec3d normal = FaceNormal(object_->mesh(), closest->face);
    const Vec3d a = FaceVertex(object_->mesh(), closest->face, 0);
    const Vec3d offset = p - closest->point.cast<double>();
    const double distance = offset.norm();
    if (InsideFace(*closest) || distance <= kMinDirectionDepth) {
      // The face's plane, in double: the float closest point's rounding would tilt the gradient.
      depths_[i] = std::max(0.0, normal.dot(a - p));
      gradients_[i] = -normal;
    } else {
      depths_[i] = distance;
      gradients_[i] = offset / distance;
    }
    if (depths_[i] <= 0.0) gradients_[i].setZero();
  }
}

void PenetrationTracker::UpdateNearSurface(const HandKinematics& kinematics,
                                           const std::array<double, 3>& trans) {
  if (!has_near_surface()) return;
  const Vec3d t(trans[0], trans[1], trans[2]);
  const double row = std::sqrt(near_surface_.scale);
  for (size_t i = 0; i < slots_.size(); ++i) {
    if (depths_[i] > 0.0) continue;
    const Vec3d p = kinematics.position(slots_[i]) + t;
    if (!p.allFinite()) continue;
    const auto closest = object_->Closest(p.cast<float>(), near_surface_.distance_m);
    if (!closest) continue;
    const Vec3d offset = p - closest->point.cast<double>();
    const double distance = offset.norm();
    const Vec3d outward = InsideFace(*closest) || distance <= kMinDirectionDepth
                              ? FaceNormal(object_->mesh(), closest->face)
                              : Vec3d(offset / distance);
    gradients_[i] = -row * outward;
  }
}

int PenetrationTracker::num_penetrating() const {
  int count = 0;
  for (double depth : depths_) count += depth > 0.0 ? 1 : 0;
  return count;
}

// --- HandEvaluationCallback ------------------------------------------------------------------

HandEvaluationCallback::HandEvaluationCallback(const HandBlocks* blocks, HandKinematics* kinematics,
                                               PenetrationTracker* penetration)
    : blocks_(blocks), kinematics_(kinematics), penetration_(penetration) {}

void HandEvaluationCallback::PrepareForEvaluation(bool evaluate_jacobians,
                                                  bool new_evaluation_point) {
  if (new_evaluation_point || !valid_) {
    kinematics_->Update(*blocks_);
    if (penetration_ != nullptr) penetration_->Update(*kinematics_, blocks_->trans);
    valid_ = true;
    near_surface_valid_ = false;
  }
  if (evaluate_jacobians && !near_surface_valid_ && penetration_ != nullptr) {
    penetration_->UpdateNearSurface(*kinematics_, blocks_->trans);
    near_surface_valid_ = true;
  }
}

// --- Cost functions --------------------------------------------------------------------------

CorrespondenceCost::CorrespondenceCost(const HandKinematics* kinematics,
                                       const std::array<int, 3>& vertices, const Vec3d& barycentric,
                                       const Vec3d& target, double weight)
    : kinematics_(kinematics),
      barycentric_(barycentric),
      target_(target),
      sqrt_weight_(std::sqrt(weight)) {
  for (int i = 0; i < 3; ++i) {
    slots_[i] = kinematics->slot(vertices[i]);
    if (slots_[i] < 0) throw std::invalid_argument("CorrespondenceCost: vertex not tracked");
  }
}

bool CorrespondenceCost::Evaluate(double const* const* parameters, double* residuals,
                                  double** jacobians) const {
  const Vec3d trans(parameters[3][0], parameters[3][1], parameters[3][2]);
  Vec3d p = trans - target_;
  for (int i = 0; i < 3; ++i) p += barycentric_[i] * kinematics_->position(slots_[i]);
  Eigen::Map<Vec3d> r(residuals);
  r = sqrt_weight_ * p;
  if (jacobians == nullptr) return true;
  const WeightedSlot terms[3] = {
      {slots_[0], barycentric_[0]}, {slots_[1], barycentric_[1]}, {slots_[2], barycentric_[2]}};
  PointJacobian J;
  kinematics_->Jacobian(terms, 3, &J);
  WriteJacobian(J, sqrt_weight_, 1.0, 0, 3, jacobians);
  return true;
}

PenetrationCost::PenetrationCost(const HandKinematics* kinematics,
                                 const PenetrationTracker* penetration, double weight)
    : kinematics_(kinematics), penetration_(penetration), sqrt_weight_(std::sqrt(weight)) {
  set_num_residuals(penetration->size());
  *mutable_parameter_block_sizes() = {kGlobalBlockSize, kArticulationBlockSize, kNumBetas,
                                      kTransBlockSize};
}

bool PenetrationCost::Evaluate(double const* const* /*parameters*/, double* residuals,
                               double** jacobians) const {
  const int n = penetration_->size();
  for (int i = 0; i < n; ++i) residuals[i] = sqrt_weight_ * penetration_->depth(i);
  if (jacobians == nullptr) return true;
  const int sizes[4] = {kGlobalBlockSize, kArticulationBlockSize, kNumBetas, kTransBlockSize};
  for (int b = 0; b < 4; ++b) {
    if (jacobians[b] != nullptr) std::fill(jacobians[b], jacobians[b] + n * sizes[b], 0.0);
  }
  for (int i = 0; i < n; ++i) {
    if (penetration_->gradient(i).isZero(0.0)) continue;
    const Eigen::RowVector3d g = sqrt_weight_ * penetration_->gradient(i).transpose();
    const WeightedSlot term{penetration_->slot(i), 1.0};
    PointJacobian J;
    kinematics_->Jacobian(&term, 1, &J);
    if (jacobians[0] != nullptr) {
      Eigen::Map<Eigen::RowVector3d>(jacobians[0] + i * kGlobalBlockSize) =
          g * J.leftCols<kGlobalBlockSize>();
    }
    if (jacobians[1] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, 1, kArticulationBlockSize>>(jacobians[1] +
                                                                   i * kArticulationBlockSize) =
          g * J.middleCols<kArticulationBlockSize>(kGlobalBlockSize);
    }
    if (jacobians[2] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, 1, kNumBetas>>(jacobians[2] + i * kNumBetas) =
          g * J.rightCols<kNumBetas>();
    }
    if (jacobians[3] != nullptr) {
      Eigen::Map<Eigen::RowVector3d>(jacobians[3] + i * kTransBlockSize) = g;
    }
  }
  return true;
}

KeypointTargetCost::KeypointTargetCost(const HandKinematics* kinematics, const Keypoints& targets,
                                       const KeypointWeights& weights)
    : kinematics_(kinematics), targets_(targets) {
  for (int k = 0; k < kNumKeypoints; ++k) sqrt_weights_[k] = std::sqrt(weights[k]);
}

bool KeypointTargetCost::Evaluate(double const* const* parameters, double* residuals,
                                  double** jacobians) const {
  const Vec3d trans(parameters[3][0], parameters[3][1], parameters[3][2]);
  for (int k = 0; k < kNumKeypoints; ++k) {
    const Vec3d p = kinematics_->keypoint(k) + kinematics_->keypoint_trans_gain(k) * trans;
    Eigen::Map<Vec3d>(residuals + 3 * k) = sqrt_weights_[k] * (p - targets_.row(k).transpose());
  }
  if (jacobians == nullptr) return true;
  PointJacobian J;
  for (int k = 0; k < kNumKeypoints; ++k) {
    kinematics_->KeypointJacobian(k, &J);
    WriteJacobian(J, sqrt_weights_[k], kinematics_->keypoint_trans_gain(k), 3 * k,
                  3 * kNumKeypoints, jacobians);
  }
  return true;
}

VertexTargetCost::VertexTargetCost(const HandKinematics* kinematics, const Points3f& targets,
                                   double weight)
    : kinematics_(kinematics), sqrt_weight_(std::sqrt(weight)) {
  for (Eigen::Index v = 0; v < targets.rows(); ++v) {
    targets_.push_back(targets.row(v).cast<double>().transpose());
    slots_.push_back(kinematics->slot(static_cast<int>(v)));
  }
  set_num_residuals(3 * static_cast<int>(targets_.size()));
  *mutable_parameter_block_sizes() = {kGlobalBlockSize, kArticulationBlockSize, kNumBetas,
                                      kTransBlockSize};
}

bool VertexTargetCost::Evaluate(double const* const* parameters, double* residuals,
                                double** jacobians) const {
  const Vec3d trans(parameters[3][0], parameters[3][1], parameters[3][2]);
  const int n = static_cast<int>(targets_.size());
  for (int i = 0; i < n; ++i) {
    Eigen::Map<Vec3d>(residuals + 3 * i) =
        sqrt_weight_ * (kinematics_->position(slots_[i]) + trans - targets_[i]);
  }
  if (jacobians == nullptr) return true;
  PointJacobian J;
  for (int i = 0; i < n; ++i) {
    const WeightedSlot term{slots_[i], 1.0};
    kinematics_->Jacobian(&term, 1, &J);
    WriteJacobian(J, sqrt_weight_, 1.0, 3 * i, 3 * n, jacobians);
  }
  return true;
}

JointLimitCost::JointLimitCost(const JointAxes& axes, double limit_weight, double off_axis_weight)
    : sqrt_limit_weight_(std::sqrt(limit_weight)),
      sqrt_off_axis_weight_(std::sqrt(off_axis_weight)) {
  for (int d = 0; d < kNumDigits; ++d) {
    for (int k = 0; k < 3; ++k) {
      Joint& joint = joints_[static_cast<std::size_t>(JointOf(d, k) - 1)];
      joint.flexion = axes.flexion(d, k);
      const Vec3d b = axes.abduction(d);
      joint.abduction = (b - b.dot(joint.flexion) * joint.flexion).normalized();
      joint.twist = joint.flexion.cross(joint.abduction);
      joint.flexion_range = FlexionRange(d, k);
      joint.abduction_range = k == 0 ? AbductionRange(d) : JointRange{0.0, 0.0};
    }
  }
}

bool JointLimitCost::Evaluate(double const* const* parameters, double* residuals,
                              double** jacobians) const {
  // The excess of `x` over `range` (0 within it) and its slope.
  const auto hinge = [](double x, const JointRange& range, double* slope) {
    *slope = x > range.max || x < range.min ? 1.0 : 0.0;
    return x > range.max ? x - range.max : x < range.min ? x - range.min : 0.0;
  };
  using Jacobian =
      Eigen::Matrix<double, 3 * (kNumJoints - 1), kArticulationBlockSize, Eigen::RowMajor>;
  const bool with_jacobian = jacobians != nullptr && jacobians[0] != nullptr;
  Eigen::Map<Jacobian> J(with_jacobian ? jacobians[0] : nullptr);
  if (with_jacobian) J.setZero();
  for (int j = 0; j < kNumJoints - 1; ++j) {
    const Joint& joint = joints_[static_cast<std::size_t>(j)];
    const Eigen::Map<const Vec3d> theta(parameters[0] + 3 * j);
    double flexion_slope = 0.0, abduction_slope = 0.0;
    residuals[3 * j] =
        sqrt_limit_weight_ * hinge(theta.dot(joint.flexion), joint.flexion_range, &flexion_slope);
    residuals[3 * j + 1] = sqrt_limit_weight_ * hinge(theta.dot(joint.abduction),
                                                      joint.abduction_range, &abduction_slope);
    residuals[3 * j + 2] = sqrt_off_axis_weight_ * theta.dot(joint.twist);
    if (!with_jacobian) continue;
    J.block<1, 3>(3 * j, 3 * j) = (sqrt_limit_weight_ * flexion_slope) * joint.flexion.transpose();
    J.block<1, 3>(3 * j + 1, 3 * j) =
        (sqrt_limit_weight_ * abduction_slope) * joint.abduction.transpose();
    J.block<1, 3>(3 * j + 2, 3 * j) = sqrt_off_axis_weight_ * joint.twist.transpose();
  }
  return true;
}

BlockPriorCost::BlockPriorCost(const double* target, int size, double weight)
    : target_(target, target + size), sqrt_weight_(std::sqrt(weight)) {
  set_num_residuals(size);
  mutable_parameter_block_sizes()->push_back(size);
}

bool BlockPriorCost::Evaluate(double const* const* parameters, double* residuals,
                              double** jacobians) const {
  const int n = static_cast<int>(target_.size());
  for (int i = 0; i < n; ++i) residuals[i] = sqrt_weight_ * (parameters[0][i] - target_[i]);
  if (jacobians != nullptr && jacobians[0] != nullptr) {
    Eigen::Map<Eigen::MatrixXd>(jacobians[0], n, n) =
        sqrt_weight_ * Eigen::MatrixXd::Identity(n, n);
  }
  return true;
}

}  // namespace toch
