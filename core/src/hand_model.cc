#include "toch/core/hand_model.h"

#include <cmath>
#include <sstream>

#include "toch/core/mirror.h"

namespace toch {
namespace {

constexpr int kNumTips = 5;
constexpr int kNumPoseCorrectives = 9 * (kNumJoints - 1);
constexpr double kWeightSumTolerance = 1e-4;
constexpr double kNegativeWeightTolerance = 1e-4;
constexpr double kRegressorSumTolerance = 1e-3;

/// Rodrigues' formula, with its Taylor expansion near zero so that a zero rotation is exact.
Eigen::Matrix3d AxisAngleToMatrix(const Eigen::Vector3d& w) {
  const double theta2 = w.squaredNorm();
  Eigen::Matrix3d K;
  K << 0, -w.z(), w.y(), w.z(), 0, -w.x(), -w.y(), w.x(), 0;
  double a, b;
  if (theta2 < 1e-16) {
    a = 1.0 - theta2 / 6.0;
    b = 0.5 - theta2 / 24.0;
  } else {
    const double theta = std::sqrt(theta2);
    a = std::sin(theta) / theta;
    b = (1.0 - std::cos(theta)) / theta2;
  }
  return Eigen::Matrix3d::Identity() + a * K + b * K * K;
}

[[noreturn]] void Fail(const std::string& origin, const std::string& what) {
  throw HandModelError(origin + ": " + what);
}

std::string Shape(Eigen::Index rows, Eigen::Index cols) {
  std::ostringstream out;
  out << "[" << rows << ", " << cols << "]";
  return out.str();
}

void CheckShape(const std::string& origin, const char* name, Eigen::Index rows, Eigen::Index cols,
                Eigen::Index want_rows, Eigen::Index want_cols) {
  if (rows != want_rows || cols != want_cols) {
    Fail(origin, std::string(name) + " has shape " + Shape(rows, cols) + ", expected " +
                     Shape(want_rows, want_cols));
  }
}

void Validate(const HandModelData& d, const std::string& origin) {
  if (d.side != Side::kRight && d.side != Side::kLeft) {
    Fail(origin, "side is neither right nor left");
  }
  const Eigen::Index V = d.v_template.rows();
  if (V == 0) Fail(origin, "v_template is empty");
  if (d.faces.rows() == 0) Fail(origin, "faces is empty");
  if (d.faces.minCoeff() < 0 || d.faces.maxCoeff() >= V) {
    Fail(origin, "faces index a vertex outside [0, " + std::to_string(V) + ")");
  }
  CheckShape(origin, "weights", d.weights.rows(), d.weights.cols(), V, kNumJoints);
  CheckShape(origin, "shapedirs", d.shapedirs.rows(), d.shapedirs.cols(), 3 * V, kNumBetas);
  CheckShape(origin, "joint_regressor", d.joint_regressor.rows(), d.joint_regressor.cols(),
             kNumJoints, V);
  CheckShape(origin, "tip_regressor", d.tip_regressor.rows(), d.tip_regressor.cols(), kNumTips, V);
  if (d.posedirs.size() != 0) {
    CheckShape(origin, "posedirs", d.posedirs.rows(), d.posedirs.cols(), 3 * V,
               kNumPoseCorrectives);
  }
  if (d.hands_mean.size() != 0 && d.hands_mean.size() != kNumPose - 3) {
    Fail(origin, "hands_mean has " + std::to_string(d.hands_mean.size()) + " values, expected " +
                     std::to_string(kNumPose - 3));
  }
  if (d.hands_components.size() != 0 &&
      (d.hands_components.cols() != kNumPose - 3 || d.hands_components.rows() > kNumPose - 3)) {
    Fail(origin, "hands_components has shape " +
                     Shape(d.hands_components.rows(), d.hands_components.cols()) +
                     ", expected [K, 45] with 1 <= K <= 45");
  }
  if (!d.v_template.allFinite() || !d.weights.allFinite() || !d.shapedirs.allFinite() ||
      !d.joint_regressor.allFinite() || !d.tip_regressor.allFinite() || !d.posedirs.allFinite() ||
      !d.hands_mean.allFinite() || !d.hands_components.allFinite()) {
    Fail(origin, "a record holds a NaN or an infinity");
  }
  if (!IsClosedAndOriented(Mesh{d.v_template, d.faces})) {
    Fail(origin, "faces do not form a closed, consistently oriented surface");
  }
  if (!(SignedVolume(Mesh{d.v_template, d.faces}) > 0.0)) {
    Fail(origin,
         "faces enclose a non-positive volume (they must be counter-clockwise from outside)");
  }
  if (d.weights.minCoeff() < -kNegativeWeightTolerance) {
    Fail(origin, "weights hold a negative value " + std::to_string(d.weights.minCoeff()));
  }
  for (const auto& [name, regressor] :
       {std::pair{"joint_regressor", &d.joint_regressor}, {"tip_regressor", &d.tip_regressor}}) {
    for (Eigen::Index r = 0; r < regressor->rows(); ++r) {
      const double sum = regressor->row(r).sum();
      if (std::abs(sum - 1.0) > kRegressorSumTolerance) {
        Fail(origin, std::string(name) + " row " + std::to_string(r) + " sums to " +
                         std::to_string(sum) + ", expected 1");
      }
    }
  }
  for (Eigen::Index v = 0; v < V; ++v) {
    const double sum = d.weights.row(v).sum();
    if (std::abs(sum - 1.0) > kWeightSumTolerance) {
      Fail(origin, "weights of vertex " + std::to_string(v) + " sum to " + std::to_string(sum) +
                       ", expected 1");
    }
  }
  if (d.parents[0] != -1) Fail(origin, "parents[0] must be -1 (the wrist is the root)");
  for (int k = 1; k < kNumJoints; ++k) {
    if (d.parents[k] < 0 || d.parents[k] >= k) {
      Fail(origin, "parents[" + std::to_string(k) + "] = " + std::to_string(d.parents[k]) +
                       " must name an earlier joint");
    }
  }
}

/// The sign of coordinate `a` under the mirror `x → −x`.
double MirrorSign(int a) { return a == 0 ? -1.0 : 1.0; }

/// Each column `c` holds value `c % 3` of a joint's axis-angle `(x, y, z)`; mirrored, it becomes
/// `(x, −y, −z)`.
void MirrorAxisAngleColumns(Eigen::MatrixXd& values) {
  for (Eigen::Index c = 0; c < values.cols(); ++c) {
    if (c % 3 != 0) values.col(c) = -values.col(c);
  }
}

}  // namespace

HandModelData Mirrored(const HandModelData& data) {
  HandModelData m = data;
  m.side = data.side == Side::kRight ? Side::kLeft : Side::kRight;
  m.v_template.col(0) = -data.v_template.col(0);
  m.faces.col(1) = data.faces.col(2);
  m.faces.col(2) = data.faces.col(1);
  for (Eigen::Index row = 0; row < m.shapedirs.rows(); row += 3) {
    m.shapedirs.row(row) = -data.shapedirs.row(row);
  }
  // Row (v, a), column 9(k − 1) + 3i + j: coordinate a of vertex v per entry (i, j) of R_k − I.
  for (Eigen::Index row = 0; row < m.posedirs.rows(); ++row) {
    for (Eigen::Index col = 0; col < m.posedirs.cols(); ++col) {
      const int i = static_cast<int>(col % 9) / 3, j = static_cast<int>(col % 3);
      if (MirrorSign(static_cast<int>(row % 3)) * MirrorSign(i) * MirrorSign(j) < 0.0) {
        m.posedirs(row, col) = -data.posedirs(row, col);
      }
    }
  }
  Eigen::MatrixXd mean = m.hands_mean.transpose();
  MirrorAxisAngleColumns(mean);
  m.hands_mean = mean.transpose();
  MirrorAxisAngleColumns(m.hands_components);
  return m;
}

HandModel::HandModel(HandModelData data, const std::string& origin) {
  Validate(data, origin);
  native_side_ = data.side;
  data_ = native_side_ == Side::kRight ? std::move(data) : Mirrored(data);
}

PosedHand HandModel::Pose(const HandParams& params) const {
  if (params.side == Side::kRight) return PoseRight(params);
  PosedHand posed = PoseRight(Mirrored(params));
  posed.vertices = MirroredPoints(std::move(posed.vertices));
  posed.keypoints.col(0) = -posed.keypoints.col(0);
  return posed;
}

Mesh HandModel::PosedMesh(const HandParams& params) const {
  if (params.side == Side::kRight) return Mesh{PoseRight(params).vertices, data_.faces};
  return MirroredMesh(Mesh{PoseRight(Mirrored(params)).vertices, data_.faces});
}

Mesh HandModel::Template(Side side) const {
  if (side == Side::kRight) return Mesh{data_.v_template, data_.faces};
  return MirroredMesh(Mesh{data_.v_template, data_.faces});
}

HandParams HandModel::Transformed(const HandParams& params,
                                  const Eigen::Isometry3d& new_T_old) const {
  if (params.side == Side::kLeft) {
    return Mirrored(Transformed(Mirrored(params), MirroredPose(new_T_old)));
  }
  const Eigen::Vector3d J0 = RestWrist(params.betas);
  const Eigen::Vector3d trans(params.trans[0], params.trans[1], params.trans[2]);
  const Eigen::Matrix3d R =
      new_T_old.linear() *
      AxisAngleToMatrix(Eigen::Vector3d(params.pose[0], params.pose[1], params.pose[2]));
  const Eigen::AngleAxisd global(R);
  const Eigen::Vector3d new_trans =
      new_T_old.linear() * (J0 + trans) + new_T_old.translation() - J0;
  HandParams out = params;
  for (int a = 0; a < 3; ++a) {
    out.pose[a] = global.angle() * global.axis()[a];
    out.trans[a] = new_trans[a];
  }
  return out;
}

Eigen::Vector3d HandModel::RestWrist(const std::array<double, kNumBetas>& betas) const {
  const Eigen::Index V = data_.v_template.rows();
  Eigen::VectorXd shaped = data_.v_template.cast<double>().reshaped<Eigen::RowMajor>();
  shaped += data_.shapedirs * Eigen::Map<const Eigen::Matrix<double, kNumBetas, 1>>(betas.data());
  return (data_.joint_regressor.row(0) * shaped.reshaped<Eigen::RowMajor>(V, 3)).transpose();
}

PosedHand HandModel::PoseRight(const HandParams& p) const {
  const Eigen::Index V = data_.v_template.rows();
  const Eigen::Map<const Eigen::Matrix<double, kNumBetas, 1>> betas(p.betas.data());

  Eigen::VectorXd shaped = data_.v_template.cast<double>().reshaped<Eigen::RowMajor>();
  shaped += data_.shapedirs * betas;
  const auto shaped_rows = shaped.reshaped<Eigen::RowMajor>(V, 3);
  const Eigen::Matrix<double, kNumJoints, 3> J = data_.joint_regressor * shaped_rows;

  std::array<Eigen::Matrix3d, kNumJoints> R;
  for (int k = 0; k < kNumJoints; ++k) {
    R[k] = AxisAngleToMatrix(Eigen::Vector3d(p.pose[3 * k], p.pose[3 * k + 1], p.pose[3 * k + 2]));
  }
  if (data_.posedirs.size() != 0) {
    Eigen::Matrix<double, kNumPoseCorrectives, 1> features;
    for (int k = 1; k < kNumJoints; ++k) {
      const Eigen::Matrix3d D = R[k] - Eigen::Matrix3d::Identity();
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) features(9 * (k - 1) + 3 * i + j) = D(i, j);
      }
    }
    shaped += data_.posedirs * features;
  }

  // World transforms of the joints, then the skinning transforms G_k · [I | −J_k].
  std::array<Eigen::Isometry3d, kNumJoints> G;
  std::array<Eigen::Matrix<double, 3, 4>, kNumJoints> A;
  for (int k = 0; k < kNumJoints; ++k) {
    Eigen::Isometry3d local = Eigen::Isometry3d::Identity();
    local.linear() = R[k];
    const int parent = data_.parents[k];
    const Eigen::Vector3d offset =
        parent < 0 ? Eigen::Vector3d(J.row(k)) : Eigen::Vector3d(J.row(k) - J.row(parent));
    local.translation() = offset;
    G[k] = parent < 0 ? local : G[parent] * local;
    A[k].leftCols<3>() = G[k].linear();
    A[k].col(3) = G[k].translation() - G[k].linear() * J.row(k).transpose();
  }

  const Eigen::Vector3d trans(p.trans[0], p.trans[1], p.trans[2]);
  PosedHand out;
  out.vertices.resize(V, 3);
  Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor> posed(V, 3);
  for (Eigen::Index v = 0; v < V; ++v) {
    Eigen::Matrix<double, 3, 4> blended = Eigen::Matrix<double, 3, 4>::Zero();
    for (int k = 0; k < kNumJoints; ++k) {
      const double w = data_.weights(v, k);
      if (w != 0.0) blended += w * A[k];
    }
    const Eigen::Vector3d rest(shaped(3 * v), shaped(3 * v + 1), shaped(3 * v + 2));
    posed.row(v) = (blended.leftCols<3>() * rest + blended.col(3) + trans).transpose();
  }
  out.vertices = posed.cast<float>();
  for (int k = 0; k < kNumJoints; ++k) {
    out.keypoints.row(k) = (G[k].translation() + trans).transpose();
  }
  out.keypoints.bottomRows<kNumTips>() = data_.tip_regressor * posed;
  return out;
}

}  // namespace toch
