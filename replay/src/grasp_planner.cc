#include "toch/replay/grasp_planner.h"

#include <ceres/ceres.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "random.h"
#include "toch/core/so3.h"

namespace toch::replay {
namespace {

constexpr double kPi = 3.14159265358979323846;
/// Where the open hand starts, before it moves in along `-n`, metres from the surface point.
constexpr double kStartDistanceM = 0.35;
/// Closing steps: the first step of a joint and the step below which it stops, radians.
constexpr double kInitialStepRad = 0.08;
constexpr double kMinStepRad = 0.005;
constexpr int kMaxClosingIterations = 150;
/// The palm of a power approach stops this far from the surface, metres.
constexpr double kPalmClearanceM = 0.0005;
/// Signed distances are searched within this radius, metres.
constexpr float kSearchM = 0.03f;
/// The refinement: contact regions farther than this from the surface are not attracted, metres.
constexpr double kAttractionReachM = 0.015;
/// Vertices nearer than this to the surface (or to another part) enter the penetration terms.
constexpr double kPenetrationBandM = 0.01;
constexpr double kSelfBandM = 0.002;
/// Targets of the refinement, metres: attracted regions end within `kAttractTargetM` of the
/// surface, every vertex at least `kSurfaceMarginM` outside it and `kSelfMarginM` outside other
/// parts.
constexpr double kAttractTargetM = 0.0005;
constexpr double kSurfaceMarginM = 0.0004;
constexpr double kSelfMarginM = 0.0004;
/// Dorsal vertices stay this much beyond the contact distance, metres.
constexpr double kDorsalMarginM = 0.0005;
/// Residual weights: per metre for distances, per radian for angles.
constexpr double kAttractWeight = 1000.0;
constexpr double kPenetrationWeight = 10000.0;
constexpr double kSelfWeight = 10000.0;
constexpr double kForceClosureWeight = 0.5;
constexpr double kAnglePriorWeight = 0.5;
constexpr double kTranslationPriorWeight = 30.0;
constexpr double kRotationPriorWeight = 2.0;
/// Bounds of the wrist's refinement: translation (metres) and rotation (radians) per axis.
constexpr double kMaxWristShiftM = 0.005;
constexpr double kMaxWristTurnRad = 0.1;
/// The refinement moves each joint angle by at most this from the closed hand, radians.
constexpr double kMaxAngleChangeRad = 0.3;
/// Wraps lay the object diagonally across the palm, from the hypothenar towards the index
/// finger's base: the knuckle line turns from the object's axis by this range, radians.
constexpr double kMinWrapDiagonalRad = 0.2;
constexpr double kMaxWrapDiagonalRad = 0.5;

constexpr int kIndex = 0, kMiddle = 1, kPinky = 2, kRing = 3;
/// The refinement's parameters: 4 per digit (3 flexions, abduction), then the wrist's shift and
/// turn.
constexpr int kNumAngles = 4 * kNumDigits;
constexpr int kNumRefineParams = kNumAngles + 6;

Vec3d FaceNormal(const Mesh& mesh, int face) {
  const Vec3d a = mesh.vertices.row(mesh.faces(face, 0)).cast<double>().transpose();
  const Vec3d b = mesh.vertices.row(mesh.faces(face, 1)).cast<double>().transpose();
  const Vec3d c = mesh.vertices.row(mesh.faces(face, 2)).cast<double>().transpose();
  return (b - a).cross(c - a).normalized();
}

/// A closest surface point and its outward normal.
struct SurfacePoint {
  double signed_distance = std::numeric_limits<double>::infinity();
  Vec3d point = Vec3d::Zero();
  Vec3d normal = Vec3d::UnitZ();
};

SurfacePoint Nearest(const RayScene& scene, const Vec3f& p) {
  SurfacePoint out;
  const auto closest = scene.Closest(p, kSearchM);
  if (!closest) return out;
  out.point = closest->point.cast<double>();
  out.normal = FaceNormal(scene.mesh(), closest->face);
  out.signed_distance = scene.Contains(p) ? -closest->distance : closest->distance;
  return out;
}

/// The type's pre-shape, closing rule, approach and contact regions, drawn at random.
struct TypePlan {
  Articulation open{};
  /// Per joint: closes to contact (true) or holds its pre-shape.
  std::array<std::array<bool, 3>, kNumDigits> closes{};
  /// The flexion at which a closing joint stops without contact.
  Articulation limit{};
  /// How the thumb's base closes: per step of `s` radians its flexion changes by
  /// `s · thumb_flexion_rate` and its abduction by `s · thumb_abduction_rate` (wraps bring the
  /// thumb in front of the palm, precision grasps sweep it towards the fingers).
  double thumb_flexion_rate = 1.0;
  double thumb_abduction_rate = 0.0;
  /// The approach direction in the hand's frame (global orientation identity).
  Vec3d approach_local = Vec3d(0, -1, 0);
  /// The point of the pre-shaped hand that faces the surface point, hand frame.
  Vec3d reference_local = Vec3d::Zero();
  bool palm_approach = false;
  /// Parts left out of a non-palm approach's first touch: the pinching segments, which pass
  /// beside the object so that it ends up between them.
  std::vector<int> straddling_parts;
  bool align_long_axis = false;
  /// The distance of the first vertex from the surface after a non-palm approach, metres.
  double clearance_m = 0.005;
  /// The refinement's attracted regions: the palm, and parts whose pads (or, for `side_parts`,
  /// any vertex) are pulled onto the surface.
  bool attract_palm = false;
  std::vector<int> pad_parts;
  std::vector<int> side_parts;
};

std::array<std::array<bool, 3>, kNumDigits> AllClose() {
  std::array<std::array<bool, 3>, kNumDigits> c{};
  for (auto& d : c) d = {true, true, true};
  return c;
}

Articulation AnatomicalMax() {
  Articulation a{};
  for (int d = 0; d < kNumDigits; ++d) {
    for (int k = 0; k < 3; ++k) a[d].flexion[k] = FlexionRange(d, k).max;
  }
  return a;
}

TypePlan DrawPlan(GraspType type, const HandAnatomy& anatomy,
                  const std::array<double, kNumBetas>& betas, Rng& rng) {
  TypePlan plan;
  plan.limit = AnatomicalMax();
  plan.closes = AllClose();
  const auto all_pads = [&plan] {
    for (int d = 0; d < kNumDigits; ++d) {
      for (int k = 0; k < 3; ++k) plan.pad_parts.push_back(JointOf(d, k));
    }
  };
  const auto finger_open = [&](double lo, double hi) {
    for (int d = 0; d < kThumb; ++d) {
      for (int k = 0; k < 3; ++k) plan.open[d].flexion[k] = rng.Uniform(lo, hi);
    }
  };
  const auto tuck = [&](int d) {
    plan.open[d].flexion = {rng.Uniform(0.5, 0.8), rng.Uniform(0.6, 0.9), rng.Uniform(0.3, 0.5)};
    plan.limit[d].flexion = {rng.Uniform(1.0, 1.4), rng.Uniform(1.2, 1.6), rng.Uniform(0.8, 1.1)};
  };
  switch (type) {
    case GraspType::kLargeWrap:
    case GraspType::kMediumWrap: {
      finger_open(0.0, 0.15);
      // Flexed fingers converge: a little spread keeps them side by side.
      plan.open[kIndex].abduction = rng.Uniform(0.05, 0.12);
      plan.open[kMiddle].abduction = rng.Uniform(-0.02, 0.02);
      plan.open[kRing].abduction = -rng.Uniform(0.05, 0.12);
      plan.open[kPinky].abduction = -rng.Uniform(0.1, 0.2);
      const bool large = type == GraspType::kLargeWrap;
      plan.open[kThumb].flexion = {large ? rng.Uniform(-0.2, 0.0) : rng.Uniform(0.0, 0.3),
                                   rng.Uniform(0.0, 0.2), rng.Uniform(0.0, 0.2)};
      plan.open[kThumb].abduction = large ? rng.Uniform(0.5, 0.8) : rng.Uniform(0.4, 0.7);
      plan.thumb_flexion_rate = 0.3;
      plan.thumb_abduction_rate = -1.0;
      plan.palm_approach = plan.align_long_axis = plan.attract_palm = true;
      all_pads();
      break;
    }
    case GraspType::kPowerSphere: {
      finger_open(0.05, 0.25);
      const double spread = rng.Uniform(0.6, 1.0);
      plan.open[kIndex].abduction = 0.15 * spread;
      plan.open[kMiddle].abduction = 0.03 * spread;
      plan.open[kRing].abduction = -0.12 * spread;
      plan.open[kPinky].abduction = -0.25 * spread;
      plan.open[kThumb].flexion = {rng.Uniform(0.0, 0.3), rng.Uniform(0.0, 0.2),
                                   rng.Uniform(0.0, 0.15)};
      plan.open[kThumb].abduction = rng.Uniform(0.3, 0.6);
      plan.thumb_flexion_rate = 0.3;
      plan.thumb_abduction_rate = -1.0;
      plan.palm_approach = plan.attract_palm = true;
      all_pads();
      break;
    }
    case GraspType::kPrecisionTripod:
    case GraspType::kPinch: {
      const bool tripod = type == GraspType::kPrecisionTripod;
      for (int d = 0; d < kThumb; ++d) {
        if (d == kIndex || (d == kMiddle && tripod)) {
          plan.open[d].flexion = {rng.Uniform(0.2, 0.45), rng.Uniform(0.2, 0.5),
                                  rng.Uniform(0.05, 0.2)};
        } else {
          tuck(d);
        }
      }
      plan.open[kThumb].flexion = {rng.Uniform(0.1, 0.4), rng.Uniform(0.0, 0.2),
                                   rng.Uniform(0.0, 0.15)};
      plan.open[kThumb].abduction = rng.Uniform(-0.2, 0.1);
      plan.thumb_flexion_rate = 1.0;
      plan.thumb_abduction_rate = 0.3;
      plan.clearance_m = rng.Uniform(0.006, 0.015);
      plan.pad_parts = {JointOf(kThumb, 2), JointOf(kIndex, 2)};
      if (tripod) plan.pad_parts.push_back(JointOf(kMiddle, 2));
      plan.straddling_parts = {JointOf(kThumb, 1), JointOf(kThumb, 2), JointOf(kIndex, 1),
                               JointOf(kIndex, 2)};
      if (tripod) {
        plan.straddling_parts.push_back(JointOf(kMiddle, 1));
        plan.straddling_parts.push_back(JointOf(kMiddle, 2));
      }
      break;
    }
    case GraspType::kLateral: {
      plan.open[kIndex].flexion = {rng.Uniform(0.5, 0.8), rng.Uniform(0.7, 1.0),
                                   rng.Uniform(0.4, 0.7)};
      plan.closes[kIndex] = {false, false, false};
      for (int d = 1; d < kThumb; ++d) tuck(d);
      plan.open[kThumb].flexion = {rng.Uniform(-0.3, 0.0), rng.Uniform(-0.1, 0.1),
                                   rng.Uniform(0.0, 0.2)};
      plan.open[kThumb].abduction = rng.Uniform(0.3, 0.6);
      plan.approach_local = Vec3d(0, -1, 1).normalized();
      plan.clearance_m = rng.Uniform(0.002, 0.006);
      plan.pad_parts = {JointOf(kThumb, 2)};
      plan.side_parts = {JointOf(kIndex, 1)};
      break;
    }
    case GraspType::kHook: {
      finger_open(0.0, 0.0);
      for (int d = 0; d < kThumb; ++d) {
        plan.open[d].flexion = {rng.Uniform(0.0, 0.2), rng.Uniform(0.2, 0.4),
                                rng.Uniform(0.1, 0.3)};
      }
      plan.open[kThumb].flexion = {rng.Uniform(-0.3, 0.0), 0.0, 0.0};
      plan.open[kThumb].abduction = rng.Uniform(0.6, 0.8);
      plan.closes[kThumb] = {false, false, false};
      plan.clearance_m = rng.Uniform(0.003, 0.008);
      for (int d = 0; d < kThumb; ++d) {
        plan.pad_parts.push_back(JointOf(d, 1));
        plan.pad_parts.push_back(JointOf(d, 2));
      }
      break;
    }
    case GraspType::kPalmSupport: {
      finger_open(0.0, 0.1);
      for (int d = 0; d < kThumb; ++d) {
        plan.limit[d].flexion = {rng.Uniform(0.2, 0.5), rng.Uniform(0.2, 0.5),
                                 rng.Uniform(0.1, 0.3)};
      }
      plan.open[kThumb].flexion = {rng.Uniform(-0.3, 0.0), 0.0, rng.Uniform(0.0, 0.1)};
      plan.open[kThumb].abduction = rng.Uniform(0.5, 0.8);
      plan.closes[kThumb] = {false, false, false};
      plan.palm_approach = plan.attract_palm = true;
      break;
    }
  }

  // The reference point, on the pre-shaped hand at the identity orientation.
  HandParams shaped;
  shaped.betas = betas;
  anatomy.SetArticulation(plan.open, shaped);
  const PosedHand pre = anatomy.model().Pose(shaped);
  const auto keypoint = [&pre](int k) -> Vec3d { return pre.keypoints.row(k).transpose(); };
  const Vec3d knuckles = 0.25 * (keypoint(1) + keypoint(4) + keypoint(7) + keypoint(10));
  const Vec3d wrist = keypoint(0);
  switch (type) {
    case GraspType::kLargeWrap:
    case GraspType::kMediumWrap:
    case GraspType::kPowerSphere:
    case GraspType::kPalmSupport:
      plan.reference_local = wrist + rng.Uniform(0.55, 0.8) * (knuckles - wrist) +
                             rng.Uniform(-0.02, 0.0) * Vec3d::UnitZ();
      break;
    case GraspType::kPrecisionTripod:
      plan.reference_local = (keypoint(16) + keypoint(17) + keypoint(18)) / 3.0;
      break;
    case GraspType::kPinch:
      plan.reference_local = 0.5 * (keypoint(16) + keypoint(17));
      break;
    case GraspType::kLateral:
      plan.reference_local = keypoint(2) + Vec3d(0.01, -0.02, 0.015);
      break;
    case GraspType::kHook:
      plan.reference_local = (keypoint(2) + keypoint(5) + keypoint(11)) / 3.0 + Vec3d(0, -0.015, 0);
      break;
  }
  return plan;
}

/// The object's largest principal axis.
Vec3d LongAxis(const Mesh& mesh) {
  const Eigen::MatrixXd points = mesh.vertices.cast<double>();
  const Eigen::RowVector3d mean = points.colwise().mean();
  const Eigen::MatrixXd centred = points.rowwise() - mean;
  const Eigen::Matrix3d covariance = centred.transpose() * centred;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(covariance);
  return eigen.eigenvectors().col(2);
}

/// The parts of each digit.
std::vector<int> DigitParts(int d) { return {JointOf(d, 0), JointOf(d, 1), JointOf(d, 2)}; }

/// The refinement's cost: every residual of one round from one posing of the hand.
class RefineCost {
 public:
  struct Target {
    int vertex;
    Vec3d point;
    Vec3d normal;
    /// The smallest distance kept from the surface's tangent plane, metres.
    double margin = 0.0;
  };
  /// Vertices to keep outside `part`.
  struct SelfGroup {
    int part;
    std::vector<int> vertices;
  };

  RefineCost(const HandAnatomy& anatomy, const HandParams& base, std::vector<Target> attract,
             std::vector<Target> surface, std::vector<SelfGroup> self, const Vec3d& centre,
             double radius, std::vector<double> start)
      : anatomy_(anatomy),
        base_(base),
        attract_(std::move(attract)),
        surface_(std::move(surface)),
        self_(std::move(self)),
        centre_(centre),
        radius_(radius),
        start_(std::move(start)) {}

  int num_residuals() const {
    std::size_t self = 0;
    for (const SelfGroup& g : self_) self += g.vertices.size();
    return static_cast<int>(attract_.size() + surface_.size() + self) + 6 + kNumRefineParams;
  }

  bool operator()(double const* const* parameters, double* residuals) const {
    const double* x = parameters[0];
    const Points3f vertices = anatomy_.model().Pose(Params(x)).vertices;
    const auto at = [&vertices](int v) -> Vec3d { return vertices.row(v).cast<double>().transpose(); };
    int r = 0;
    Eigen::Matrix<double, 6, 1> wrench = Eigen::Matrix<double, 6, 1>::Zero();
    for (const Target& t : attract_) {
      const Vec3d p = at(t.vertex);
      residuals[r++] = kAttractWeight * std::max(0.0, t.normal.dot(p - t.point) - kAttractTargetM);
      wrench.head<3>() += t.normal;
      wrench.tail<3>() += (p - centre_).cross(t.normal) / radius_;
    }
    for (const Target& t : surface_) {
      residuals[r++] =
          kPenetrationWeight * std::max(0.0, t.margin - t.normal.dot(at(t.vertex) - t.point));
    }
    for (const SelfGroup& g : self_) {
      for (const double depth : anatomy_.Depths(vertices, g.vertices, g.part)) {
        residuals[r++] = kSelfWeight * std::max(0.0, depth + kSelfMarginM);
      }
    }
    const double scale = attract_.empty() ? 0.0 : kForceClosureWeight / attract_.size();
    for (int k = 0; k < 6; ++k) residuals[r++] = scale * wrench[k];
    for (int k = 0; k < kNumRefineParams; ++k) {
      const double weight = k < kNumAngles       ? kAnglePriorWeight
                            : k < kNumAngles + 3 ? kTranslationPriorWeight
                                                 : kRotationPriorWeight;
      residuals[r++] = weight * (x[k] - start_[static_cast<std::size_t>(k)]);
    }
    return true;
  }

  /// The hand of parameters `x`.
  HandParams Params(const double* x) const { return ParamsOf(anatomy_, base_, x); }

  static HandParams ParamsOf(const HandAnatomy& anatomy, const HandParams& base, const double* x) {
    HandParams hand = base;
    Articulation angles{};
    for (int d = 0; d < kNumDigits; ++d) {
      for (int k = 0; k < 3; ++k) angles[d].flexion[k] = x[4 * d + k];
      angles[d].abduction = x[4 * d + 3];
    }
    anatomy.SetArticulation(angles, hand);
    const Eigen::Matrix3d R0 = so3::Exp(Vec3d(base.pose[0], base.pose[1], base.pose[2]));
    const Vec3d turn(x[kNumAngles + 3], x[kNumAngles + 4], x[kNumAngles + 5]);
    const Vec3d orient = so3::Log(so3::Exp(turn) * R0);
    for (int a = 0; a < 3; ++a) {
      hand.pose[a] = orient[a];
      hand.trans[a] = base.trans[a] + x[kNumAngles + a];
    }
    return hand;
  }

 private:
  const HandAnatomy& anatomy_;
  HandParams base_;
  std::vector<Target> attract_;
  std::vector<Target> surface_;
  std::vector<SelfGroup> self_;
  Vec3d centre_;
  double radius_;
  std::vector<double> start_;
};

}  // namespace

Status GraspPlanner::Options::Validate() const {
  if (!(step_penetration_m >= 0.0 && step_penetration_m <= quality.max_penetration_m)) {
    return ViolatedConstraint("GraspPlanner::Options::step_penetration_m", step_penetration_m,
                              "in [0, quality.max_penetration_m]");
  }
  if (!(refine_rounds >= 0 && refine_rounds <= 10)) {
    return ViolatedConstraint("GraspPlanner::Options::refine_rounds", refine_rounds, "in [0, 10]");
  }
  if (!(refine_iterations >= 1 && refine_iterations <= 200)) {
    return ViolatedConstraint("GraspPlanner::Options::refine_iterations", refine_iterations,
                              "in [1, 200]");
  }
  return quality.Validate();
}

GraspPlanner::GraspPlanner(const HandModel& model, const Options& options)
    : model_(model), options_(options), anatomy_(model) {
  if (const Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
}

std::optional<PlannedGrasp> GraspPlanner::Plan(const RayScene& scene, const RayDevice& device,
                                               GraspType type,
                                               const std::array<double, kNumBetas>& betas,
                                               const Vec3d& point, const Vec3d& normal,
                                               std::uint64_t seed) const {
  Rng rng(seed);
  const Vec3d n = normal.normalized();
  TypePlan plan = DrawPlan(type, anatomy_, betas, rng);

  // 1. Orientation: the approach direction along -n, then the roll about n.
  const Eigen::Matrix3d facing =
      Eigen::Quaterniond::FromTwoVectors(plan.approach_local, -n).toRotationMatrix();
  double roll = rng.Uniform(0.0, 2.0 * kPi);
  if (plan.align_long_axis) {
    const Vec3d axis = LongAxis(scene.mesh());
    const Vec3d tangent = axis - axis.dot(n) * n;
    if (tangent.norm() > 0.3) {
      // The roll that turns the knuckle line (the hand's z) onto the axis, up to 0.3 rad off.
      const Vec3d z = facing * Vec3d::UnitZ();
      const Vec3d t = tangent.normalized();
      roll = std::atan2(z.cross(t).dot(n), z.dot(t)) +
             rng.Uniform(kMinWrapDiagonalRad, kMaxWrapDiagonalRad) +
             (rng.Bernoulli(0.5) ? kPi : 0.0);
    }
  }
  const Eigen::Matrix3d R = Eigen::AngleAxisd(roll, n).toRotationMatrix() * facing;
  HandParams hand;
  hand.betas = betas;
  const Vec3d wrist = model_.RestWrist(betas);
  const Vec3d orient = so3::Log(R);
  const Vec3d trans0 = point + kStartDistanceM * n - R * (plan.reference_local - wrist) - wrist;
  for (int a = 0; a < 3; ++a) {
    hand.pose[a] = orient[a];
    hand.trans[a] = trans0[a];
  }
  anatomy_.SetArticulation(plan.open, hand);

  // 2. Approach along -n.
  const Vec3f direction = (-n).cast<float>();
  const auto first_touch = [&](const Points3f& vertices, const std::vector<int>* subset) {
    double t_min = std::numeric_limits<double>::infinity();
    const auto cast = [&](int v) {
      const Vec3f origin = vertices.row(v).transpose();
      const auto hit = scene.FirstHit(origin, direction, 0.0f, 2.0f * kStartDistanceM);
      if (!hit) return true;
      if (hit->normal.dot(direction) > 0.0f) return false;  // starts inside
      t_min = std::min(t_min, static_cast<double>(hit->t));
      return true;
    };
    if (subset) {
      for (int v : *subset) {
        if (!cast(v)) return -1.0;
      }
    } else {
      for (int v = 0; v < model_.num_vertices(); ++v) {
        if (!cast(v)) return -1.0;
      }
    }
    return t_min;
  };
  const auto shift = [&hand, &n](double distance) {
    for (int a = 0; a < 3; ++a) hand.trans[a] -= distance * n[a];
  };
  const auto digit_penetrates = [&](const Points3f& vertices, int d) {
    for (int part : DigitParts(d)) {
      for (int v : anatomy_.part_vertices()[static_cast<std::size_t>(part)]) {
        const Vec3f p = vertices.row(v).transpose();
        if (SignedDistance(scene, p, kSearchM) < -options_.step_penetration_m) return true;
      }
    }
    return false;
  };
  if (plan.palm_approach) {
    // The palm and the whole thumb metacarpal (the thenar's rim reaches out below the palm).
    std::vector<int> palm_and_thenar = anatomy_.palm_surface();
    const auto& thenar = anatomy_.part_vertices()[static_cast<std::size_t>(JointOf(kThumb, 0))];
    palm_and_thenar.insert(palm_and_thenar.end(), thenar.begin(), thenar.end());
    const double t = first_touch(model_.Pose(hand).vertices, &palm_and_thenar);
    if (!(t > 0.0) || !std::isfinite(t)) return std::nullopt;
    shift(t - kPalmClearanceM);
    // A digit in the way opens to its extension limit.
    Points3f vertices = model_.Pose(hand).vertices;
    for (int d = 0; d < kNumDigits; ++d) {
      if (!digit_penetrates(vertices, d)) continue;
      for (int k = 0; k < 3; ++k) plan.open[d].flexion[k] = d == kThumb ? 0.0 : FlexionRange(d, k).min;
      if (d == kThumb) plan.open[d].abduction = AbductionRange(d).max;
      anatomy_.SetArticulation(plan.open, hand);
      vertices = model_.Pose(hand).vertices;
      if (digit_penetrates(vertices, d)) return std::nullopt;
    }
  } else if (plan.straddling_parts.empty()) {
    const double t = first_touch(model_.Pose(hand).vertices, nullptr);
    if (!(t > 0.0) || !std::isfinite(t)) return std::nullopt;
    shift(t - plan.clearance_m);
  } else {
    std::vector<int> leading;
    for (int v = 0; v < model_.num_vertices(); ++v) {
      const int part = anatomy_.PartOf(v);
      if (std::find(plan.straddling_parts.begin(), plan.straddling_parts.end(), part) ==
          plan.straddling_parts.end()) {
        leading.push_back(v);
      }
    }
    const double t = first_touch(model_.Pose(hand).vertices, &leading);
    if (!(t > 0.0) || !std::isfinite(t)) return std::nullopt;
    shift(t - plan.clearance_m);
    // The straddling digits must pass beside the object.
    const Points3f vertices = model_.Pose(hand).vertices;
    for (int d : {kThumb, kIndex, kMiddle}) {
      if (digit_penetrates(vertices, d)) return std::nullopt;
    }
  }

  // 3. Per-joint closing.
  Articulation angles = plan.open;
  std::array<std::array<bool, 3>, kNumDigits> moving{};
  std::array<double, kNumDigits> step{};
  for (int d = 0; d < kNumDigits; ++d) {
    for (int k = 0; k < 3; ++k) {
      moving[d][k] = plan.closes[d][k] && angles[d].flexion[k] < plan.limit[d].flexion[k];
    }
    step[d] = kInitialStepRad;
  }
  // Self-penetration is judged against the open hand's, so that digits side by side at the start
  // (within the polytopes' slack) may close.
  std::vector<int> all_digit_parts;
  for (int d = 0; d < kNumDigits; ++d) {
    for (int part : DigitParts(d)) all_digit_parts.push_back(part);
  }
  const std::array<double, kNumJoints> self_start =
      anatomy_.PartDepths(model_.Pose(hand).vertices, all_digit_parts);
  PlannedGrasp out;
  out.type = type;
  out.point = point;
  out.normal = n;
  out.closing.push_back(hand);
  const double stop_distance = 0.5 * options_.quality.contact_distance_m;
  const double dorsal_clearance = options_.quality.contact_distance_m + kDorsalMarginM;
  for (int iteration = 0; iteration < kMaxClosingIterations; ++iteration) {
    Articulation proposal = angles;
    std::array<bool, kNumDigits> proposed{};
    for (int d = 0; d < kNumDigits; ++d) {
      for (int k = 0; k < 3; ++k) {
        if (!moving[d][k]) continue;
        const double rate = d == kThumb && k == 0 ? plan.thumb_flexion_rate : 1.0;
        proposal[d].flexion[k] =
            std::min(angles[d].flexion[k] + rate * step[d], plan.limit[d].flexion[k]);
        if (d == kThumb && k == 0) {
          const JointRange r = AbductionRange(kThumb);
          proposal[d].abduction = std::clamp(
              angles[d].abduction + plan.thumb_abduction_rate * step[d], r.min, r.max);
        }
        proposed[d] = true;
      }
    }
    if (std::none_of(proposed.begin(), proposed.end(), [](bool b) { return b; })) break;
    HandParams trial = hand;
    anatomy_.SetArticulation(proposal, trial);
    const Points3f vertices = model_.Pose(trial).vertices;
    std::vector<int> moved_parts;
    for (int d = 0; d < kNumDigits; ++d) {
      if (proposed[d]) {
        for (int part : DigitParts(d)) moved_parts.push_back(part);
      }
    }
    const std::array<double, kNumJoints> self = anatomy_.PartDepths(vertices, moved_parts);
    bool accepted_any = false;
    for (int d = 0; d < kNumDigits; ++d) {
      if (!proposed[d]) continue;
      std::array<double, 3> nearest{};
      std::array<bool, 3> hits{};
      for (int k = 0; k < 3; ++k) {
        const int part = JointOf(d, k);
        nearest[k] = std::numeric_limits<double>::infinity();
        // A segment whose joints (its own and the proximal ones) all stopped has not moved.
        bool segment_moves = false;
        for (int j = 0; j <= k; ++j) segment_moves = segment_moves || moving[d][j];
        if (!segment_moves) continue;
        bool dorsal_touch = false;
        for (int v : anatomy_.part_vertices()[static_cast<std::size_t>(part)]) {
          const Vec3f q = vertices.row(v).transpose();
          const double sd = SignedDistance(scene, q, kSearchM);
          nearest[k] = std::min(nearest[k], sd);
          // A nail or the back of a digit must not touch: an over-curled digit.
          dorsal_touch = dorsal_touch || (anatomy_.IsDorsal(v) && sd <= dorsal_clearance);
        }
        hits[k] = nearest[k] < -options_.step_penetration_m || dorsal_touch ||
                  self[static_cast<std::size_t>(part)] >
                      self_start[static_cast<std::size_t>(part)] + options_.step_penetration_m;
      }
      if (hits[0] || hits[1] || hits[2]) {
        step[d] *= 0.5;
        if (step[d] < kMinStepRad) {
          // The segments hit stop with their proximal joints; the others close on.
          for (int k = 0; k < 3; ++k) {
            if (hits[k]) {
              for (int j = 0; j <= k; ++j) moving[d][j] = false;
            }
          }
          step[d] = kInitialStepRad;
        }
        continue;
      }
      angles[d] = proposal[d];
      accepted_any = true;
      for (int k = 0; k < 3; ++k) {
        if (nearest[k] <= stop_distance) {
          for (int j = 0; j <= k; ++j) moving[d][j] = false;
        }
        if (angles[d].flexion[k] >= plan.limit[d].flexion[k]) moving[d][k] = false;
        if (d == kThumb && k == 0 && plan.thumb_abduction_rate != 0.0) {
          const JointRange r = AbductionRange(kThumb);
          if (angles[d].abduction <= r.min || angles[d].abduction >= r.max) moving[d][k] = false;
        }
      }
    }
    if (accepted_any) {
      HandParams state = hand;
      anatomy_.SetArticulation(angles, state);
      out.closing.push_back(state);
    }
  }
  anatomy_.SetArticulation(angles, hand);
  out.closing.back() = hand;

  // A grasp whose required regions (the palm; a precision or lateral grasp's pads) stayed out
  // of the refinement's reach fails here.
  {
    const Points3f vertices = model_.Pose(hand).vertices;
    const auto out_of_reach = [&](const std::vector<int>& region) {
      double nearest = std::numeric_limits<double>::infinity();
      for (int v : region) {
        nearest = std::min(nearest, SignedDistance(scene, vertices.row(v).transpose(), kSearchM));
      }
      return !(nearest < kAttractionReachM);
    };
    bool hopeless = plan.attract_palm && out_of_reach(anatomy_.palm_surface());
    if (type == GraspType::kPrecisionTripod || type == GraspType::kPinch ||
        type == GraspType::kLateral) {
      for (int part : plan.pad_parts) {
        hopeless = hopeless || out_of_reach(anatomy_.pads()[static_cast<std::size_t>(part)]);
      }
    }
    if (hopeless) {
      out.quality = EvaluateGrasp(anatomy_, hand, scene, device, type, options_.quality);
      out.accepted = false;
      return out;
    }
  }

  // 4. Refinement.
  const Mesh& object = scene.mesh();
  const Vec3d lo = object.vertices.colwise().minCoeff().cast<double>().transpose();
  const Vec3d hi = object.vertices.colwise().maxCoeff().cast<double>().transpose();
  const Vec3d centre = 0.5 * (lo + hi);
  const double radius = 0.5 * (hi - lo).norm();
  std::vector<double> x(kNumRefineParams, 0.0);
  for (int d = 0; d < kNumDigits; ++d) {
    for (int k = 0; k < 3; ++k) x[static_cast<std::size_t>(4 * d + k)] = angles[d].flexion[k];
    x[static_cast<std::size_t>(4 * d + 3)] = angles[d].abduction;
  }
  const std::vector<double> closed = x;
  HandParams refined = hand;
  for (int round = 0; round < options_.refine_rounds; ++round) {
    const Points3f vertices = model_.Pose(refined).vertices;
    std::vector<RefineCost::Target> attract, surface;
    std::vector<SurfacePoint> nearest(static_cast<std::size_t>(model_.num_vertices()));
    for (int v = 0; v < model_.num_vertices(); ++v) {
      nearest[static_cast<std::size_t>(v)] = Nearest(scene, vertices.row(v).transpose());
      const SurfacePoint& s = nearest[static_cast<std::size_t>(v)];
      if (s.signed_distance < kPenetrationBandM) {
        surface.push_back({v, s.point, s.normal,
                           anatomy_.IsDorsal(v) ? dorsal_clearance : kSurfaceMarginM});
      }
    }
    const auto attract_nearest = [&](const std::vector<int>& region) {
      int best = -1;
      for (int v : region) {
        if (best < 0 || nearest[static_cast<std::size_t>(v)].signed_distance <
                            nearest[static_cast<std::size_t>(best)].signed_distance) {
          best = v;
        }
      }
      if (best < 0 || !(nearest[static_cast<std::size_t>(best)].signed_distance < kAttractionReachM)) {
        return;
      }
      const SurfacePoint& s = nearest[static_cast<std::size_t>(best)];
      attract.push_back({best, s.point, s.normal, 0.0});
    };
    if (plan.attract_palm) attract_nearest(anatomy_.palm_surface());
    for (int part : plan.pad_parts) attract_nearest(anatomy_.pads()[static_cast<std::size_t>(part)]);
    for (int part : plan.side_parts) {
      attract_nearest(anatomy_.part_vertices()[static_cast<std::size_t>(part)]);
    }
    // Digit vertices within 2 mm of a non-adjacent part.
    std::vector<RefineCost::SelfGroup> self;
    for (int p = 0; p < kNumJoints; ++p) {
      // Only vertices within the part's bounding sphere (plus the band) can be near it.
      const auto& part = anatomy_.part_vertices()[static_cast<std::size_t>(p)];
      Vec3d centre_p = Vec3d::Zero();
      for (int v : part) centre_p += vertices.row(v).cast<double>().transpose();
      centre_p /= static_cast<double>(std::max<std::size_t>(1, part.size()));
      double reach = 0.0;
      for (int v : part) {
        reach = std::max(reach, (vertices.row(v).cast<double>().transpose() - centre_p).norm());
      }
      reach += kSelfBandM;
      std::vector<int> candidates;
      for (int v = 0; v < model_.num_vertices(); ++v) {
        const int own = anatomy_.PartOf(v);
        if (own == kPalmPart || anatomy_.Adjacent(own, p)) continue;
        if ((vertices.row(v).cast<double>().transpose() - centre_p).norm() <= reach) {
          candidates.push_back(v);
        }
      }
      const std::vector<double> depths = anatomy_.Depths(vertices, candidates, p);
      RefineCost::SelfGroup group{p, {}};
      for (std::size_t i = 0; i < candidates.size(); ++i) {
        if (depths[i] > -kSelfBandM) group.vertices.push_back(candidates[i]);
      }
      if (!group.vertices.empty()) self.push_back(std::move(group));
    }
    auto* functor = new RefineCost(anatomy_, hand, std::move(attract), std::move(surface),
                                   std::move(self), centre, radius, closed);
    auto* cost = new ceres::DynamicNumericDiffCostFunction<RefineCost, ceres::FORWARD>(functor);
    cost->AddParameterBlock(kNumRefineParams);
    cost->SetNumResiduals(functor->num_residuals());
    ceres::Problem problem;
    problem.AddResidualBlock(cost, nullptr, x.data());
    for (int d = 0; d < kNumDigits; ++d) {
      for (int k = 0; k < 3; ++k) {
        const JointRange r = FlexionRange(d, k);
        const double c = closed[static_cast<std::size_t>(4 * d + k)];
        problem.SetParameterLowerBound(x.data(), 4 * d + k, std::max(r.min, c - kMaxAngleChangeRad));
        problem.SetParameterUpperBound(x.data(), 4 * d + k, std::min(r.max, c + kMaxAngleChangeRad));
      }
      const JointRange r = AbductionRange(d);
      const double c = closed[static_cast<std::size_t>(4 * d + 3)];
      problem.SetParameterLowerBound(x.data(), 4 * d + 3, std::max(r.min, c - kMaxAngleChangeRad));
      problem.SetParameterUpperBound(x.data(), 4 * d + 3, std::min(r.max, c + kMaxAngleChangeRad));
    }
    for (int a = 0; a < 6; ++a) {
      const double bound = a < 3 ? kMaxWristShiftM : kMaxWristTurnRad;
      problem.SetParameterLowerBound(x.data(), kNumAngles + a, -bound);
      problem.SetParameterUpperBound(x.data(), kNumAngles + a, bound);
    }
    ceres::Solver::Options solver;
    solver.linear_solver_type = ceres::DENSE_QR;
    solver.max_num_iterations = options_.refine_iterations;
    solver.num_threads = 1;
    solver.logging_type = ceres::SILENT;
    solver.minimizer_progress_to_stdout = false;
    ceres::Solver::Summary summary;
    ceres::Solve(solver, &problem, &summary);
    refined = RefineCost::ParamsOf(anatomy_, hand, x.data());
  }

  // 5. Evaluation: the refined grasp, unless only the closed one passes.
  const GraspQualityOptions& q = options_.quality;
  GraspQuality quality = EvaluateGrasp(anatomy_, refined, scene, device, type, q);
  bool accepted = Accepted(quality, type, q);
  if (!accepted && options_.refine_rounds > 0) {
    GraspQuality unrefined = EvaluateGrasp(anatomy_, hand, scene, device, type, q);
    if (Accepted(unrefined, type, q)) {
      quality = std::move(unrefined);
      refined = hand;
      accepted = true;
    }
  }
  out.closing.push_back(refined);
  out.quality = std::move(quality);
  out.accepted = accepted;
  return out;
}

}  // namespace toch::replay
