#include "toch/replay/synth.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "random.h"
#include "toch/core/metrics.h"
#include "toch/core/sampling.h"

namespace toch::replay {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr int kNumDigits = 5;
constexpr int kThumb = 4;
/// Digit `f` (MANO order: index, middle, pinky, ring, thumb) has joints `1 + 3f + k`.
constexpr int JointOf(int digit, int segment) { return 1 + 3 * digit + segment; }

/// Flexion of every joint, radians about its flexion axis, `[digit][segment]`.
using Flexion = std::array<std::array<double, 3>, kNumDigits>;

/// Where the open hand starts, before it moves in along `-n`, metres from the surface point.
constexpr double kStartDistanceM = 0.35;
/// Signed distances are searched within this radius, metres; beyond, a point counts as far.
constexpr float kDistanceSearchM = 0.03f;
/// Closing steps: the first step of a digit and the step below which it stops, radians.
constexpr double kInitialStepRad = 0.06;
constexpr double kMinStepRad = 0.004;
constexpr int kMaxClosingIterations = 120;
/// The joint limits of flexion, radians, `[segment]`.
constexpr std::array<double, 3> kFingerFlexLimit = {1.6, 1.9, 1.4};
constexpr std::array<double, 3> kThumbFlexLimit = {1.0, 1.0, 1.3};

std::string Describe(double value) {
  std::ostringstream s;
  s << value;
  return s.str();
}

Status Violated(const std::string& field, double value, const std::string& rule) {
  return Status::Error("SequenceSynthesizer::Options::" + field + " = " + Describe(value) +
                       ". Violated constraint: " + rule);
}

/// The minimum-jerk profile `10u^3 - 15u^4 + 6u^5` on [0, 1]: zero velocity and acceleration at
/// both ends.
double MinJerk(double u) {
  u = std::clamp(u, 0.0, 1.0);
  return u * u * u * (10.0 + u * (-15.0 + 6.0 * u));
}

Vec3d AxisAngleOf(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

/// The wrist's rest joint of the shaped hand (`J_0` of `betas`), metres.
Vec3d RestWrist(const HandModel& model, const std::array<double, kNumBetas>& betas) {
  const HandModelData& d = model.data();
  const Eigen::Map<const Eigen::Matrix<double, kNumBetas, 1>> beta(betas.data());
  Vec3d wrist = Vec3d::Zero();
  for (int v = 0; v < model.num_vertices(); ++v) {
    const double w = d.joint_regressor(0, v);
    if (w == 0.0) continue;
    const Vec3d shaped =
        d.v_template.row(v).cast<double>().transpose() + d.shapedirs.middleRows(3 * v, 3) * beta;
    wrist += w * shaped;
  }
  return wrist;
}

/// The signed distance of `p` to the closed surface of `scene`, negative inside, metres; `+inf`
/// beyond `kDistanceSearchM`. The sign is `RayScene::Contains`' vote (a closest face's normal is
/// ambiguous where the closest point lies on an edge).
double SignedDistance(const RayScene& scene, const Vec3f& p) {
  const auto closest = scene.Closest(p, kDistanceSearchM);
  if (!closest) return std::numeric_limits<double>::infinity();
  return scene.Contains(p) ? -closest->distance : closest->distance;
}

/// A uniformly random rotation (a normalised 4-d Gaussian as quaternion).
Eigen::Quaterniond RandomRotation(Rng& rng) {
  Eigen::Quaterniond q;
  do {
    q = Eigen::Quaterniond(rng.Normal(), rng.Normal(), rng.Normal(), rng.Normal());
  } while (q.norm() < 1e-6);
  return q.normalized();
}

/// A random unit vector.
Vec3d RandomDirection(Rng& rng) {
  Vec3d v;
  do {
    v = Vec3d(rng.Normal(), rng.Normal(), rng.Normal());
  } while (v.norm() < 1e-6);
  return v.normalized();
}

/// The vertices of each digit's segment: those whose largest skinning weight is that joint's.
std::array<std::array<std::vector<int>, 3>, kNumDigits> SegmentVertices(const HandModel& model) {
  std::array<std::array<std::vector<int>, 3>, kNumDigits> segments;
  const Eigen::MatrixXd& w = model.data().weights;
  for (int v = 0; v < model.num_vertices(); ++v) {
    Eigen::Index joint = 0;
    w.row(v).maxCoeff(&joint);
    if (joint == 0) continue;
    segments[(joint - 1) / 3][(joint - 1) % 3].push_back(v);
  }
  return segments;
}

}  // namespace

const char* GraspTypeName(GraspType type) {
  switch (type) {
    case GraspType::kPower:
      return "power";
    case GraspType::kPrecision:
      return "precision";
    case GraspType::kLateral:
      return "lateral";
  }
  return "unknown";
}

namespace {

Mesh MirroredMesh(const Mesh& mesh) {
  Mesh out = mesh;
  out.vertices.col(0) = -out.vertices.col(0);
  out.faces.col(1).swap(out.faces.col(2));
  return out;
}

}  // namespace

GraspTarget::GraspTarget(const RayDevice& device, SynthObject object)
    : object_(std::move(object)),
      right_(device, object_.mesh),
      mirrored_(device, MirroredMesh(object_.mesh)) {}

int CountTouchingSegments(const HandModel& model, const Points3f& hand_vertices,
                          const RayScene& object, double distance_m) {
  int count = 0;
  for (const auto& digit : SegmentVertices(model)) {
    for (const auto& segment : digit) {
      for (int v : segment) {
        const Vec3f p = hand_vertices.row(v).transpose();
        if (SignedDistance(object, p) <= distance_m) {
          ++count;
          break;
        }
      }
    }
  }
  return count;
}

Status SequenceSynthesizer::Options::Validate() const {
  if (!(fps > 0.0 && fps <= 1000.0)) return Violated("fps", fps, "0 < fps <= 1000");
  if (!(min_duration_s > 0.0)) return Violated("min_duration_s", min_duration_s, "> 0");
  if (!(max_duration_s >= min_duration_s && max_duration_s <= 600.0)) {
    return Violated("max_duration_s", max_duration_s, "min_duration_s <= max_duration_s <= 600");
  }
  if (!(min_duration_s * fps >= 10.0)) {
    return Violated("min_duration_s", min_duration_s, "at least 10 frames at fps");
  }
  if (!(min_approach_distance_m >= 0.02)) {
    return Violated("min_approach_distance_m", min_approach_distance_m, ">= 0.02");
  }
  if (!(max_approach_distance_m >= min_approach_distance_m && max_approach_distance_m <= 1.0)) {
    return Violated("max_approach_distance_m", max_approach_distance_m,
                    "min_approach_distance_m <= max_approach_distance_m <= 1");
  }
  if (!(power_weight >= 0.0)) return Violated("power_weight", power_weight, ">= 0");
  if (!(precision_weight >= 0.0)) return Violated("precision_weight", precision_weight, ">= 0");
  if (!(lateral_weight >= 0.0)) return Violated("lateral_weight", lateral_weight, ">= 0");
  if (!(power_weight + precision_weight + lateral_weight > 0.0)) {
    return Violated("power_weight", power_weight, "the three grasp weights sum to more than 0");
  }
  if (!(left_hand_probability >= 0.0 && left_hand_probability <= 1.0)) {
    return Violated("left_hand_probability", left_hand_probability, "in [0, 1]");
  }
  if (!(max_abs_beta >= 0.0 && max_abs_beta <= 3.0)) {
    return Violated("max_abs_beta", max_abs_beta, "in [0, 3] (the model's supported shape box)");
  }
  if (!(max_hold_rotation_rad >= 0.0 && max_hold_rotation_rad <= kPi)) {
    return Violated("max_hold_rotation_rad", max_hold_rotation_rad, "in [0, pi]");
  }
  if (!(max_hold_translation_m >= 0.0 && max_hold_translation_m <= 2.0)) {
    return Violated("max_hold_translation_m", max_hold_translation_m, "in [0, 2]");
  }
  if (!(touch_distance_m > 0.0 && touch_distance_m <= 0.01)) {
    return Violated("touch_distance_m", touch_distance_m, "in (0, 0.01]");
  }
  if (!(step_penetration_m >= 0.0 && step_penetration_m <= max_penetration_m)) {
    return Violated("step_penetration_m", step_penetration_m, "in [0, max_penetration_m]");
  }
  if (!(max_penetration_m >= 0.0 && max_penetration_m <= 0.01)) {
    return Violated("max_penetration_m", max_penetration_m, "in [0, 0.01]");
  }
  if (!(min_power_segments >= 0 && min_power_segments <= 3 * kNumDigits)) {
    return Violated("min_power_segments", min_power_segments, "in [0, 15]");
  }
  if (!(max_attempts >= 1)) return Violated("max_attempts", max_attempts, ">= 1");
  return Status::Ok();
}

struct SequenceSynthesizer::Impl {
  explicit Impl(const HandModel& m) : model(m), segments(SegmentVertices(m)) {
    HandParams rest;
    const PosedHand posed = model.Pose(rest);
    const Vec3d palm_target =
        0.5 * (posed.keypoints.row(1) + posed.keypoints.row(4)).transpose() + Vec3d(0, -0.04, 0);
    const Vec3d tip = posed.keypoints.row(16).transpose();
    for (int k = 0; k < 3; ++k) {
      const Vec3d joint = posed.keypoints.row(JointOf(kThumb, k)).transpose();
      thumb_axes[k] = (tip - joint).cross(palm_target - joint).normalized();
    }
  }

  /// The flexion axis of a joint in its parent's frame.
  Vec3d Axis(int digit, int segment) const {
    return digit == kThumb ? thumb_axes[segment] : Vec3d::UnitZ();
  }

  /// The articulation `pose[3:48]` of `flexion` with the digits spread about y by `spread`.
  void SetArticulation(const Flexion& flexion, const std::array<double, kNumDigits>& spread,
                       HandParams& params) const {
    for (int f = 0; f < kNumDigits; ++f) {
      for (int k = 0; k < 3; ++k) {
        Vec3d aa = flexion[f][k] * Axis(f, k);
        if (k == 0) aa += spread[f] * Vec3d::UnitY();
        for (int a = 0; a < 3; ++a) params.pose[3 * JointOf(f, k) + a] = aa[a];
      }
    }
  }

  const HandModel& model;
  std::array<std::array<std::vector<int>, 3>, kNumDigits> segments;
  std::array<Vec3d, 3> thumb_axes;
};

SequenceSynthesizer::SequenceSynthesizer(const HandModel& model, const Options& options)
    : options_(options) {
  if (const Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  impl_ = std::make_unique<Impl>(model);
}

SequenceSynthesizer::~SequenceSynthesizer() = default;

namespace {

/// One grasp type's open pre-shape and closing rule, drawn at random.
struct GraspPlan {
  Flexion open{};
  std::array<double, kNumDigits> spread{};
  /// Per digit: closes to contact (true) or holds its pre-shape.
  std::array<bool, kNumDigits> closes{};
  /// The flexion at which a closing digit stops without contact, `[digit][segment]`.
  Flexion limit{};
  /// The hand's approach direction and reference point in the hand's frame (global orientation
  /// identity, wrist at the rest joint).
  Vec3d approach_local = Vec3d(0, -1, 0);
  Vec3d reference_local = Vec3d::Zero();
  /// Distance backed off after the first touch, metres.
  double clearance_m = 0.002;
};

GraspPlan PlanGrasp(GraspType type, const PosedHand& rest, Rng& rng) {
  GraspPlan plan;
  for (int f = 0; f < kNumDigits; ++f) {
    plan.limit[f] = f == kThumb ? kThumbFlexLimit : kFingerFlexLimit;
  }
  plan.spread = {rng.Uniform(0.0, 0.1), rng.Uniform(-0.03, 0.03), -rng.Uniform(0.0, 0.15),
                 -rng.Uniform(0.0, 0.08), rng.Uniform(-0.05, 0.05)};
  const Vec3d knuckles = 0.25 * (rest.keypoints.row(1) + rest.keypoints.row(4) +
                                 rest.keypoints.row(7) + rest.keypoints.row(10))
                                    .transpose();
  const Vec3d wrist = rest.keypoints.row(0).transpose();
  switch (type) {
    case GraspType::kPower: {
      for (int f = 0; f < kThumb; ++f) {
        for (int k = 0; k < 3; ++k) plan.open[f][k] = rng.Uniform(0.05, 0.25);
      }
      plan.open[kThumb] = {rng.Uniform(-0.5, -0.2), rng.Uniform(-0.1, 0.1), rng.Uniform(0.0, 0.2)};
      plan.closes.fill(true);
      // The palm's centre, between the wrist and the knuckles.
      plan.reference_local = wrist + rng.Uniform(0.55, 0.8) * (knuckles - wrist);
      plan.clearance_m = rng.Uniform(0.001, 0.004);
      break;
    }
    case GraspType::kPrecision: {
      const bool tripod = rng.Bernoulli(0.5);
      for (int f = 0; f < kThumb; ++f) {
        const bool participates = f == 0 || (f == 1 && tripod);
        for (int k = 0; k < 3; ++k) {
          plan.open[f][k] = participates ? rng.Uniform(0.2, 0.5) : rng.Uniform(0.3, 0.6);
          if (!participates) plan.limit[f][k] = rng.Uniform(0.8, 1.3);
        }
      }
      plan.open[kThumb] = {rng.Uniform(-0.2, 0.1), rng.Uniform(0.0, 0.2), rng.Uniform(0.0, 0.2)};
      plan.closes.fill(true);
      // Between the thumb's and the index finger's tips.
      plan.reference_local =
          0.5 * (rest.keypoints.row(16) + rest.keypoints.row(17)).transpose() + Vec3d(0.01, 0, 0);
      plan.clearance_m = rng.Uniform(0.008, 0.02);
      break;
    }
    case GraspType::kLateral: {
      plan.open[0] = {rng.Uniform(0.6, 0.9), rng.Uniform(0.8, 1.1), rng.Uniform(0.5, 0.8)};
      for (int f = 1; f < kThumb; ++f) plan.open[f] = {1.3, 1.5, 1.1};
      plan.open[kThumb] = {rng.Uniform(-0.6, -0.3), rng.Uniform(-0.1, 0.1), rng.Uniform(0.0, 0.2)};
      plan.closes = {false, false, false, false, true};
      plan.approach_local = Vec3d(0, -1, 1).normalized();
      // The radial side of the index finger's middle phalanx, roughly.
      plan.reference_local = rest.keypoints.row(2).transpose() + Vec3d(0.01, -0.02, 0.015);
      plan.clearance_m = rng.Uniform(0.002, 0.006);
      break;
    }
  }
  return plan;
}

}  // namespace

std::optional<SyntheticSequence> SequenceSynthesizer::Generate(const GraspTarget& target,
                                                               const std::string& stream,
                                                               std::uint64_t seed) const {
  const Options& o = options_;
  const HandModel& model = impl_->model;
  Rng rng(seed);

  SyntheticSequence out;
  out.side = rng.Bernoulli(o.left_hand_probability) ? Side::kLeft : Side::kRight;
  {
    const double total = o.power_weight + o.precision_weight + o.lateral_weight;
    const double u = rng.Uniform01() * total;
    out.grasp = u < o.power_weight                        ? GraspType::kPower
                : u < o.power_weight + o.precision_weight ? GraspType::kPrecision
                                                          : GraspType::kLateral;
  }
  HandParams hand;  // A right hand in the frame of `scene` (the object or its mirror image).
  for (double& beta : hand.betas) beta = std::clamp(rng.Normal(), -o.max_abs_beta, o.max_abs_beta);
  const Vec3d wrist = RestWrist(model, hand.betas);
  const PosedHand rest = model.Pose(hand);
  const RayScene& scene = target.scene(out.side);

  // The closing path from the open pre-shape to the grasp, one entry per accepted step.
  std::vector<Flexion> path;
  GraspPlan plan;
  Vec3d normal_obj = Vec3d::UnitZ();
  bool found = false;
  for (int attempt = 0; attempt < o.max_attempts && !found; ++attempt) {
    const SurfaceSamples sample = SampleSurface(scene.mesh(), 1, rng.Seed());
    const Vec3d p = sample.points.row(0).cast<double>().transpose();
    const Vec3d n = sample.normals.row(0).cast<double>().transpose().normalized();
    plan = PlanGrasp(out.grasp, rest, rng);
    const Eigen::Matrix3d R =
        Eigen::AngleAxisd(rng.Uniform(0.0, 2.0 * kPi), n).toRotationMatrix() *
        Eigen::Quaterniond::FromTwoVectors(plan.approach_local, -n).toRotationMatrix();
    const Vec3d orient = AxisAngleOf(R);
    const Vec3d trans0 = p + kStartDistanceM * n - R * (plan.reference_local - wrist) - wrist;
    for (int a = 0; a < 3; ++a) {
      hand.pose[a] = orient[a];
      hand.trans[a] = trans0[a];
    }
    impl_->SetArticulation(plan.open, plan.spread, hand);

    // Move in along -n until the first vertex touches.
    const PosedHand open = model.Pose(hand);
    const Vec3f direction = (-n).cast<float>();
    double first_touch = std::numeric_limits<double>::infinity();
    bool starts_inside = false;
    for (int v = 0; v < model.num_vertices() && !starts_inside; ++v) {
      const Vec3f origin = open.vertices.row(v).transpose();
      const auto hit = scene.FirstHit(origin, direction, 0.0f, 2.0f * kStartDistanceM);
      if (!hit) continue;
      if (hit->normal.dot(direction) > 0.0f) starts_inside = true;
      first_touch = std::min(first_touch, static_cast<double>(hit->t));
    }
    if (starts_inside || !std::isfinite(first_touch)) continue;
    const Vec3d trans = trans0 - (first_touch - plan.clearance_m) * n;
    for (int a = 0; a < 3; ++a) hand.trans[a] = trans[a];

    // Close the digits (see the file comment of synth.h).
    Flexion flexion = plan.open;
    std::array<std::array<bool, 3>, kNumDigits> moving{};
    std::array<double, kNumDigits> step{};
    for (int f = 0; f < kNumDigits; ++f) {
      for (int k = 0; k < 3; ++k) moving[f][k] = plan.closes[f] && flexion[f][k] < plan.limit[f][k];
      step[f] = kInitialStepRad;
    }
    path.assign(1, flexion);
    const double stop_distance = 0.5 * o.touch_distance_m;
    for (int iteration = 0; iteration < kMaxClosingIterations; ++iteration) {
      Flexion proposal = flexion;
      std::array<bool, kNumDigits> proposed{};
      for (int f = 0; f < kNumDigits; ++f) {
        for (int k = 0; k < 3; ++k) {
          if (!moving[f][k]) continue;
          proposal[f][k] = std::min(flexion[f][k] + step[f], plan.limit[f][k]);
          proposed[f] = true;
        }
      }
      if (std::none_of(proposed.begin(), proposed.end(), [](bool b) { return b; })) break;
      HandParams trial = hand;
      impl_->SetArticulation(proposal, plan.spread, trial);
      const Points3f vertices = model.Pose(trial).vertices;
      bool accepted_any = false;
      for (int f = 0; f < kNumDigits; ++f) {
        if (!proposed[f]) continue;
        std::array<double, 3> nearest{};
        for (int k = 0; k < 3; ++k) {
          nearest[k] = std::numeric_limits<double>::infinity();
          for (int v : impl_->segments[f][k]) {
            const Vec3f q = vertices.row(v).transpose();
            nearest[k] = std::min(nearest[k], SignedDistance(scene, q));
          }
        }
        if (*std::min_element(nearest.begin(), nearest.end()) < -o.step_penetration_m) {
          step[f] *= 0.5;
          if (step[f] < kMinStepRad) moving[f].fill(false);
          continue;
        }
        flexion[f] = proposal[f];
        accepted_any = true;
        for (int k = 0; k < 3; ++k) {
          if (nearest[k] <= stop_distance) {
            for (int j = 0; j <= k; ++j) moving[f][j] = false;
          }
          if (flexion[f][k] >= plan.limit[f][k]) moving[f][k] = false;
        }
      }
      if (accepted_any) path.push_back(flexion);
    }
    impl_->SetArticulation(flexion, plan.spread, hand);

    // Accept or try another surface point.
    const Points3f grasp_vertices = model.Pose(hand).vertices;
    const PenetrationDepth penetration = ComputePenetrationDepth(grasp_vertices, scene);
    if (penetration.max_mm > 1000.0 * o.max_penetration_m) continue;
    std::array<bool, kNumDigits> digit_touches{};
    int touching = 0;
    for (int f = 0; f < kNumDigits; ++f) {
      for (int k = 0; k < 3; ++k) {
        for (int v : impl_->segments[f][k]) {
          const Vec3f q = grasp_vertices.row(v).transpose();
          if (SignedDistance(scene, q) <= o.touch_distance_m) {
            ++touching;
            digit_touches[f] = true;
            break;
          }
        }
      }
    }
    const bool thumb_and_other =
        digit_touches[kThumb] && std::any_of(digit_touches.begin(), digit_touches.begin() + kThumb,
                                             [](bool b) { return b; });
    switch (out.grasp) {
      case GraspType::kPower:
        found = touching >= o.min_power_segments;
        break;
      case GraspType::kPrecision:
        found = thumb_and_other;
        break;
      case GraspType::kLateral:
        found = digit_touches[kThumb] && digit_touches[0];
        break;
    }
    if (found) {
      normal_obj = n;
      out.num_touching_segments = touching;
      out.max_penetration_mm = penetration.max_mm;
    }
  }
  if (!found) return std::nullopt;

  // The timeline: phase lengths in frames.
  const int num_frames = std::max(
      10, static_cast<int>(std::lround(rng.Uniform(o.min_duration_s, o.max_duration_s) * o.fps)));
  std::array<int, kNumPhases> length{};
  length[0] = std::max(3, static_cast<int>(rng.Uniform(0.2, 0.3) * num_frames));
  length[1] = std::max(2, static_cast<int>(rng.Uniform(0.1, 0.2) * num_frames));
  length[3] = std::max(2, static_cast<int>(rng.Uniform(0.08, 0.15) * num_frames));
  length[4] = std::max(2, static_cast<int>(rng.Uniform(0.1, 0.2) * num_frames));
  length[2] = std::max(1, num_frames - length[0] - length[1] - length[3] - length[4]);
  int total = 0;
  for (int p = 0; p < kNumPhases; ++p) {
    out.phase_starts[p] = total;
    total += length[p];
  }
  const double approach_m = rng.Uniform(o.min_approach_distance_m, o.max_approach_distance_m);
  const double retreat_m = rng.Uniform(o.min_approach_distance_m, o.max_approach_distance_m);

  // The object's motion in the world: at rest, a smooth rotation and translation during the hold,
  // at rest again.
  const Eigen::Quaterniond q_world_start = RandomRotation(rng);
  const Vec3d t_world_start(rng.Uniform(-0.3, 0.3), rng.Uniform(-0.3, 0.3), rng.Uniform(0.6, 1.0));
  const Vec3d rotation_axis = RandomDirection(rng);
  const Vec3d wobble_axis = RandomDirection(rng);
  const double rotation_rad = rng.Uniform(0.2, 1.0) * o.max_hold_rotation_rad;
  const double wobble_rad = rng.Uniform(0.0, 0.3) * o.max_hold_rotation_rad;
  const Vec3d translation_m =
      rng.Uniform(0.2, 1.0) * o.max_hold_translation_m * RandomDirection(rng);

  const auto flexion_along_path = [&](double u) {
    const double x = std::clamp(u, 0.0, 1.0) * static_cast<double>(path.size() - 1);
    const auto i = std::min(static_cast<std::size_t>(x), path.size() - 1);
    const std::size_t j = std::min(i + 1, path.size() - 1);
    const double w = x - static_cast<double>(i);
    Flexion f{};
    for (int d = 0; d < kNumDigits; ++d) {
      for (int k = 0; k < 3; ++k) f[d][k] = (1.0 - w) * path[i][d][k] + w * path[j][d][k];
    }
    return f;
  };

  const Vec3d grasp_trans(hand.trans[0], hand.trans[1], hand.trans[2]);
  out.frames.resize(static_cast<std::size_t>(total));
  for (int i = 0; i < total; ++i) {
    HandParams h = hand;
    Vec3d offset = Vec3d::Zero();
    Flexion flexion = path.back();
    double hold_u = 0.0;
    const auto progress = [&](int phase) {
      return static_cast<double>(i - out.phase_starts[phase] + 1) / length[phase];
    };
    if (i < out.phase_starts[1]) {
      offset = approach_m * (1.0 - MinJerk(static_cast<double>(i) / length[0])) * normal_obj;
      flexion = path.front();
    } else if (i < out.phase_starts[2]) {
      flexion = flexion_along_path(progress(1));
    } else if (i < out.phase_starts[3]) {
      hold_u = progress(2);
    } else if (i < out.phase_starts[4]) {
      hold_u = 1.0;
      flexion = flexion_along_path(1.0 - progress(3));
    } else {
      hold_u = 1.0;
      offset = retreat_m * MinJerk(progress(4)) * normal_obj;
      flexion = path.front();
    }
    impl_->SetArticulation(flexion, plan.spread, h);
    const Vec3d trans = grasp_trans + offset;
    for (int a = 0; a < 3; ++a) h.trans[a] = trans[a];
    if (out.side == Side::kLeft) h = Mirrored(h);
    if (i == out.phase_starts[2]) out.hand_in_obj = h;

    const double s = MinJerk(hold_u);
    const double bump = std::pow(std::sin(kPi * hold_u), 2);
    const Eigen::Quaterniond q_world_object =
        (Eigen::AngleAxisd(s * rotation_rad, rotation_axis) *
         Eigen::AngleAxisd(bump * wobble_rad, wobble_axis) * q_world_start)
            .normalized();
    const Vec3d t_world_object = t_world_start + s * translation_m;

    transports::FrameMsg& frame = out.frames[static_cast<std::size_t>(i)];
    frame.stream = stream;
    frame.seq = static_cast<std::uint64_t>(i);
    frame.t_ns = std::llround(static_cast<double>(i) * 1e9 / o.fps);
    Eigen::Isometry3d world_T_object = Eigen::Isometry3d::Identity();
    world_T_object.linear() = q_world_object.toRotationMatrix();
    world_T_object.translation() = t_world_object;
    frame.hand = model.Transformed(h, world_T_object);
    frame.object.id = target.object().id;
    frame.object.q_wxyz = {q_world_object.w(), q_world_object.x(), q_world_object.y(),
                           q_world_object.z()};
    frame.object.t = {t_world_object.x(), t_world_object.y(), t_world_object.z()};
  }
  return out;
}

}  // namespace toch::replay
