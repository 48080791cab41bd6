#include "toch/replay/force_closure.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace toch::replay {
namespace {

constexpr double kPi = 3.14159265358979323846;
/// A point is in the hull when the least-squares residual of its convex combination is below
/// this, relative to the scale of the problem (the wrenches have norms of about 1).
constexpr double kInsideTolerance = 1e-9;

/// Lawson and Hanson's active-set solution of `min ||A x - b||` subject to `x >= 0`; returns the
/// residual norm.
double NonNegativeLeastSquaresResidual(const Eigen::MatrixXd& A, const Eigen::VectorXd& b) {
  const Eigen::Index n = A.cols();
  Eigen::VectorXd x = Eigen::VectorXd::Zero(n);
  std::vector<bool> passive(static_cast<std::size_t>(n), false);
  const double tolerance = 1e-12 * std::max(1.0, A.cwiseAbs().maxCoeff() * b.norm());
  const int max_iterations = 3 * static_cast<int>(n) + 10;
  for (int iteration = 0; iteration < max_iterations; ++iteration) {
    const Eigen::VectorXd w = A.transpose() * (b - A * x);
    Eigen::Index best = -1;
    for (Eigen::Index j = 0; j < n; ++j) {
      if (!passive[j] && w[j] > tolerance && (best < 0 || w[j] > w[best])) best = j;
    }
    if (best < 0) break;
    passive[best] = true;
    while (true) {
      std::vector<Eigen::Index> set;
      for (Eigen::Index j = 0; j < n; ++j) {
        if (passive[j]) set.push_back(j);
      }
      if (set.empty()) break;
      Eigen::MatrixXd Ap(A.rows(), static_cast<Eigen::Index>(set.size()));
      for (std::size_t k = 0; k < set.size(); ++k) Ap.col(static_cast<Eigen::Index>(k)) = A.col(set[k]);
      const Eigen::VectorXd sp = Ap.colPivHouseholderQr().solve(b);
      if (sp.minCoeff() > 0.0) {
        x.setZero();
        for (std::size_t k = 0; k < set.size(); ++k) x[set[k]] = sp[static_cast<Eigen::Index>(k)];
        break;
      }
      double alpha = 1.0;
      for (std::size_t k = 0; k < set.size(); ++k) {
        const double s = sp[static_cast<Eigen::Index>(k)];
        const double gap = x[set[k]] - s;
        if (s <= 0.0) alpha = std::min(alpha, gap > 0.0 ? x[set[k]] / gap : 0.0);
      }
      for (std::size_t k = 0; k < set.size(); ++k) {
        const Eigen::Index j = set[k];
        x[j] += alpha * (sp[static_cast<Eigen::Index>(k)] - x[j]);
        if (x[j] <= tolerance) {
          x[j] = 0.0;
          passive[j] = false;
        }
      }
    }
  }
  return (A * x - b).norm();
}

/// Two unit vectors orthogonal to `n` and to each other.
std::pair<Vec3d, Vec3d> TangentBasis(const Vec3d& n) {
  const Vec3d helper = std::abs(n.x()) < 0.9 ? Vec3d::UnitX() : Vec3d::UnitY();
  const Vec3d t1 = n.cross(helper).normalized();
  return {t1, n.cross(t1)};
}

}  // namespace

Status ForceClosureOptions::Validate() const {
  if (!(friction > 0.0 && friction <= 10.0)) {
    return ViolatedConstraint("ForceClosureOptions::friction", friction, "in (0, 10]");
  }
  if (!(cone_edges >= 3 && cone_edges <= 64)) {
    return ViolatedConstraint("ForceClosureOptions::cone_edges", cone_edges, "in [3, 64]");
  }
  if (!(torsion_radius_m >= 0.0 && torsion_radius_m <= 0.05)) {
    return ViolatedConstraint("ForceClosureOptions::torsion_radius_m", torsion_radius_m,
                              "in [0, 0.05]");
  }
  if (!(margin > 0.0 && margin < 1.0)) {
    return ViolatedConstraint("ForceClosureOptions::margin", margin, "in (0, 1)");
  }
  return Status::Ok();
}

bool IsForceClosure(const std::vector<GraspContact>& contacts, const Vec3d& reference,
                    double torque_scale_m, const ForceClosureOptions& options) {
  if (const Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  if (!(torque_scale_m > 0.0) || !std::isfinite(torque_scale_m)) {
    throw std::invalid_argument("IsForceClosure: torque_scale_m must be positive and finite");
  }
  if (contacts.size() < 2) return false;
  const int per_contact = 2 * options.cone_edges;
  // Rows 0-5: the wrench; row 6: the convex combination's weights sum to one.
  Eigen::MatrixXd A(7, static_cast<Eigen::Index>(contacts.size()) * per_contact);
  Eigen::Index column = 0;
  const double torsion = options.friction * options.torsion_radius_m;
  for (const GraspContact& c : contacts) {
    const Vec3d inward = -c.normal.normalized();
    const auto [t1, t2] = TangentBasis(inward);
    const Vec3d arm = c.point - reference;
    for (int j = 0; j < options.cone_edges; ++j) {
      const double phi = 2.0 * kPi * j / options.cone_edges;
      const Vec3d f = inward + options.friction * (std::cos(phi) * t1 + std::sin(phi) * t2);
      for (const double sign : {1.0, -1.0}) {
        A.col(column).head<3>() = f;
        A.col(column).segment<3>(3) = (arm.cross(f) + sign * torsion * inward) / torque_scale_m;
        A(6, column) = 1.0;
        ++column;
      }
    }
  }
  Eigen::VectorXd b(7);
  for (int k = 0; k < 6; ++k) {
    for (const double sign : {1.0, -1.0}) {
      b.setZero();
      b[k] = sign * options.margin;
      b[6] = 1.0;
      if (NonNegativeLeastSquaresResidual(A, b) > kInsideTolerance) return false;
    }
  }
  return true;
}

}  // namespace toch::replay
