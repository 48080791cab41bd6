#include "toch/replay/synth.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <utility>

#include "random.h"
#include "toch/core/metrics.h"
#include "toch/core/sampling.h"

namespace toch::replay {
namespace {

constexpr double kPi = 3.14159265358979323846;
/// Surface points drawn per planned attempt, at most, to find one whose thickness suits the type.
constexpr int kThicknessDraws = 24;
/// The object's part within this distance of the line through the surface point along its normal
/// gives the thickness there, metres.
constexpr double kThicknessRadiusM = 0.02;
/// The approach and retreat paths, and a regrasp's transit, are checked at these fractions of
/// their length.
constexpr std::array<double, 6> kPathChecks = {0.05, 0.1, 0.2, 0.35, 0.6, 1.0};
/// A regrasp's second grasp: its normal within 70 degrees of the first's, its point at least 2 cm
/// from it; the transit's lifts off the surface, tried in order.
constexpr double kRegraspMaxNormalCos = 0.342;
constexpr double kRegraspMinShiftM = 0.02;
constexpr std::array<double, 3> kRegraspLiftsM = {0.03, 0.06, 0.09};

/// The minimum-jerk profile `10u^3 - 15u^4 + 6u^5` on [0, 1]: zero velocity and acceleration at
/// both ends.
double MinJerk(double u) {
  u = std::clamp(u, 0.0, 1.0);
  return u * u * u * (10.0 + u * (-15.0 + 6.0 * u));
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

/// The extent along `n` of the object's vertices within `kThicknessRadiusM` of the line through
/// `p` along `n`, metres.
double ThicknessAt(const Mesh& mesh, const Vec3d& p, const Vec3d& n) {
  double lo = std::numeric_limits<double>::infinity();
  double hi = -lo;
  for (Eigen::Index v = 0; v < mesh.vertices.rows(); ++v) {
    const Vec3d x = mesh.vertices.row(v).cast<double>().transpose() - p;
    const double along = x.dot(n);
    if ((x - along * n).squaredNorm() > kThicknessRadiusM * kThicknessRadiusM) continue;
    lo = std::min(lo, along);
    hi = std::max(hi, along);
  }
  return hi > lo ? hi - lo : 0.0;
}

/// `a` and `b` blended by `w` in [0, 1] (the pose's axis-angle vectors linearly: the states of
/// a closing path are close).
HandParams Blend(const HandParams& a, const HandParams& b, double w) {
  HandParams out = a;
  for (std::size_t i = 0; i < out.pose.size(); ++i) out.pose[i] = (1.0 - w) * a.pose[i] + w * b.pose[i];
  for (int k = 0; k < 3; ++k) out.trans[k] = (1.0 - w) * a.trans[k] + w * b.trans[k];
  return out;
}

HandParams Shifted(HandParams hand, const Vec3d& offset) {
  for (int k = 0; k < 3; ++k) hand.trans[k] += offset[k];
  return hand;
}

}  // namespace

namespace {

Mesh MirroredMesh(const Mesh& mesh) {
  Mesh out = mesh;
  out.vertices.col(0) = -out.vertices.col(0);
  out.faces.col(1).swap(out.faces.col(2));
  return out;
}

}  // namespace

GraspTarget::GraspTarget(const RayDevice& device, SynthObject object)
    : device_(&device),
      object_(std::move(object)),
      right_(device, object_.mesh),
      mirrored_(device, MirroredMesh(object_.mesh)) {}

int CountTouchingSegments(const HandModel& model, const Points3f& hand_vertices,
                          const RayScene& object, double distance_m) {
  const HandAnatomy anatomy(model);
  int count = 0;
  for (int part = 1; part < kNumJoints; ++part) {
    for (int v : anatomy.part_vertices()[static_cast<std::size_t>(part)]) {
      const Vec3f p = hand_vertices.row(v).transpose();
      if (SignedDistance(object, p) <= distance_m) {
        ++count;
        break;
      }
    }
  }
  return count;
}

void DescribePhases(const SyntheticSequence& sequence, RecordingHeader& header) {
  header.phase_starts = sequence.phase_starts;
  header.phase_names.clear();
  for (Phase phase : sequence.phases) header.phase_names.emplace_back(PhaseName(phase));
}

Status SequenceSynthesizer::Options::Validate() const {
  if (!(fps > 0.0 && fps <= 1000.0)) {
    return ViolatedConstraint("SequenceSynthesizer::Options::fps", fps, "0 < fps <= 1000");
  }
  if (!(min_duration_s > 0.0)) {
    return ViolatedConstraint("SequenceSynthesizer::Options::min_duration_s", min_duration_s,
                              "> 0");
  }
  if (!(max_duration_s >= min_duration_s && max_duration_s <= 600.0)) {
    return ViolatedConstraint("SequenceSynthesizer::Options::max_duration_s", max_duration_s,
                              "min_duration_s <= max_duration_s <= 600");
  }
  if (!(min_duration_s * fps >= 10.0)) {
    return ViolatedConstraint("SequenceSynthesizer::Options::min_duration_s", min_duration_s,
                              "at least 10 frames at fps");
  }
  if (!(min_approach_distance_m >= 0.02)) {
    return ViolatedConstraint("SequenceSynthesizer::Options::min_approach_distance_m",
                              min_approach_distance_m, ">= 0.02");
  }
  if (!(max_approach_distance_m >= min_approach_distance_m && max_approach_distance_m <= 1.0)) {
    return ViolatedConstraint("SequenceSynthesizer::Options::max_approach_distance_m",
                              max_approach_distance_m,
                              "min_approach_distance_m <= max_approach_distance_m <= 1");
  }
  double total_weight = 0.0;
  for (GraspType type : AllGraspTypes()) {
    const GraspTypeOptions& g = grasp_types[static_cast<std::size_t>(type)];
    if (const Status s = g.Validate(GraspTypeName(type)); !s.ok()) return s;
    total_weight += g.weight;
  }
  if (!(total_weight > 0.0)) {
    return ViolatedConstraint("SequenceSynthesizer::Options::grasp_types", total_weight,
                              "the grasp types' weights sum to more than 0");
  }
  if (!(left_hand_probability >= 0.0 && left_hand_probability <= 1.0)) {
    return ViolatedConstraint("SequenceSynthesizer::Options::left_hand_probability",
                              left_hand_probability, "in [0, 1]");
  }
  if (!(max_abs_beta >= 0.0 && max_abs_beta <= 3.0)) {
    return ViolatedConstraint("SequenceSynthesizer::Options::max_abs_beta", max_abs_beta,
                              "in [0, 3] (the model's supported shape box)");
  }
  if (!(max_approach_tilt_rad >= 0.0 && max_approach_tilt_rad < 0.5 * kPi)) {
    return ViolatedConstraint("SequenceSynthesizer::Options::max_approach_tilt_rad",
                              max_approach_tilt_rad, "in [0, pi/2)");
  }
  if (!(min_lift_m >= 0.0)) {
    return ViolatedConstraint("SequenceSynthesizer::Options::min_lift_m", min_lift_m, ">= 0");
  }
  if (!(max_lift_m >= min_lift_m && max_lift_m <= 1.0)) {
    return ViolatedConstraint("SequenceSynthesizer::Options::max_lift_m", max_lift_m,
                              "min_lift_m <= max_lift_m <= 1");
  }
  if (!(max_hold_rotation_rad >= 0.0 && max_hold_rotation_rad <= kPi)) {
    return ViolatedConstraint("SequenceSynthesizer::Options::max_hold_rotation_rad",
                              max_hold_rotation_rad, "in [0, pi]");
  }
  if (!(max_hold_translation_m >= 0.0 && max_hold_translation_m <= 2.0)) {
    return ViolatedConstraint("SequenceSynthesizer::Options::max_hold_translation_m",
                              max_hold_translation_m, "in [0, 2]");
  }
  if (!(max_attempts >= 1)) {
    return ViolatedConstraint("SequenceSynthesizer::Options::max_attempts", max_attempts, ">= 1");
  }
  if (!(regrasp_probability >= 0.0 && regrasp_probability <= 1.0)) {
    return ViolatedConstraint("SequenceSynthesizer::Options::regrasp_probability",
                              regrasp_probability, "in [0, 1]");
  }
  return planner.Validate();
}

struct SequenceSynthesizer::Impl {
  Impl(const HandModel& m, const GraspPlanner::Options& o) : model(m), planner(m, o) {}
  const HandModel& model;
  GraspPlanner planner;
};

SequenceSynthesizer::SequenceSynthesizer(const HandModel& model, const Options& options)
    : options_(options) {
  if (const Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  impl_ = std::make_unique<Impl>(model, options.planner);
}

SequenceSynthesizer::~SequenceSynthesizer() = default;

namespace {

/// A type drawn by the weights, from one uniform draw.
GraspType DrawType(const std::array<GraspTypeOptions, kNumGraspTypes>& types, Rng& rng) {
  double total = 0.0;
  for (const GraspTypeOptions& g : types) total += g.weight;
  double u = rng.Uniform01() * total;
  for (GraspType type : AllGraspTypes()) {
    const double w = types[static_cast<std::size_t>(type)].weight;
    if (w > 0.0 && u < w) return type;
    u -= w;
  }
  return AllGraspTypes().back();
}

}  // namespace

GraspType SequenceSynthesizer::DrawGraspType(std::uint64_t seed) const {
  Rng rng(seed);
  return DrawType(options_.grasp_types, rng);
}

std::optional<SyntheticSequence> SequenceSynthesizer::Generate(const GraspTarget& target,
                                                               const std::string& stream,
                                                               std::uint64_t seed,
                                                               std::optional<GraspType> type) const {
  const Options& o = options_;
  const HandModel& model = impl_->model;
  Rng rng(seed);

  SyntheticSequence out;
  out.side = rng.Bernoulli(o.left_hand_probability) ? Side::kLeft : Side::kRight;
  out.grasp = type ? *type : DrawType(o.grasp_types, rng);
  const GraspTypeOptions& range = o.grasp_types[static_cast<std::size_t>(out.grasp)];
  std::array<double, kNumBetas> betas{};
  for (double& beta : betas) beta = std::clamp(rng.Normal(), -o.max_abs_beta, o.max_abs_beta);
  const RayScene& scene = target.scene(out.side);

  // An accepted grasp at a surface point that suits the type (and `admits`), in `max_attempts`.
  const auto find_grasp = [&](const auto& admits) {
    std::optional<PlannedGrasp> grasp;
    for (int attempt = 0; attempt < o.max_attempts && !grasp; ++attempt) {
      Vec3d p = Vec3d::Zero(), n = Vec3d::UnitZ();
      bool suits = false;
      for (int draw = 0; draw < kThicknessDraws && !suits; ++draw) {
        const SurfaceSamples sample = SampleSurface(scene.mesh(), 1, rng.Seed());
        p = sample.points.row(0).cast<double>().transpose();
        n = sample.normals.row(0).cast<double>().transpose().normalized();
        const double thickness = ThicknessAt(scene.mesh(), p, n);
        suits = thickness >= range.min_thickness_m && thickness <= range.max_thickness_m &&
                admits(p, n);
      }
      if (!suits) continue;
      auto planned =
          impl_->planner.Plan(scene, target.device(), out.grasp, betas, p, n, rng.Seed());
      if (planned && planned->accepted) grasp = std::move(planned);
    }
    return grasp;
  };
  const std::optional<PlannedGrasp> first =
      find_grasp([](const Vec3d&, const Vec3d&) { return true; });
  if (!first) return std::nullopt;

  // The regrasp: a second grasp near the first, reached over the surface with the object at
  // rest.
  const double max_depth_m = o.planner.quality.max_penetration_m;
  const auto clear_of_object = [&](const HandParams& hand) {
    return ComputePenetrationDepth(model.Pose(hand).vertices, scene).max_mm <= 1000.0 * max_depth_m;
  };
  std::optional<PlannedGrasp> second;
  Vec3d transit_lift = Vec3d::Zero();
  if (out.grasp != GraspType::kPalmSupport && rng.Bernoulli(o.regrasp_probability)) {
    second = find_grasp([&](const Vec3d& p, const Vec3d& n) {
      return n.dot(first->normal) >= kRegraspMaxNormalCos && (p - first->point).norm() >= kRegraspMinShiftM;
    });
    if (second) {
      const Vec3d up = (first->normal + second->normal).normalized();
      bool clear = false;
      for (double lift_m : kRegraspLiftsM) {
        clear = true;
        for (double f : kPathChecks) {
          const double s = MinJerk(f);
          clear = clear && clear_of_object(Shifted(
                               Blend(first->closing.front(), second->closing.front(), s),
                               lift_m * std::sin(kPi * f) * up));
        }
        if (clear) {
          transit_lift = lift_m * up;
          break;
        }
      }
      if (!clear) second.reset();
    }
  }
  const PlannedGrasp& held = second ? *second : *first;
  out.quality = held.quality;
  out.num_touching_segments = held.quality.num_touching_segments;
  out.max_penetration_mm = 1000.0 * held.quality.hand_in_object_m;
  const std::vector<HandParams>& path = held.closing;
  const Vec3d normal_obj = held.normal;

  // Approach and retreat directions: tilted from the normal where the open hand's path stays
  // clear of the object. The approach leads to the first grasp, the retreat leaves the held one.
  const auto clear_direction = [&](const HandParams& hand, const Vec3d& normal, double distance) {
    const Vec3d tangent = RandomDirection(rng).cross(normal);
    const double tilt = rng.Uniform(0.0, o.max_approach_tilt_rad);
    if (tangent.norm() < 1e-6) return normal;
    const Vec3d direction =
        (std::cos(tilt) * normal + std::sin(tilt) * tangent.normalized()).normalized();
    for (double f : kPathChecks) {
      if (!clear_of_object(Shifted(hand, f * distance * direction))) return normal;
    }
    return direction;
  };
  const double approach_m = rng.Uniform(o.min_approach_distance_m, o.max_approach_distance_m);
  const double retreat_m = rng.Uniform(o.min_approach_distance_m, o.max_approach_distance_m);
  const Vec3d approach_dir = clear_direction(first->closing.front(), first->normal, approach_m);
  const Vec3d retreat_dir = clear_direction(path.front(), normal_obj, retreat_m);

  // The timeline: the phases and their lengths in frames.
  const int num_frames = std::max(
      10, static_cast<int>(std::lround(rng.Uniform(o.min_duration_s, o.max_duration_s) * o.fps)));
  const int approach_frames = std::max(3, static_cast<int>(rng.Uniform(0.2, 0.3) * num_frames));
  const int grasp_frames = std::max(2, static_cast<int>(rng.Uniform(0.1, 0.2) * num_frames));
  const int release_frames = std::max(2, static_cast<int>(rng.Uniform(0.08, 0.15) * num_frames));
  const int retreat_frames = std::max(2, static_cast<int>(rng.Uniform(0.1, 0.2) * num_frames));
  const int hold_frames =
      std::max(1, num_frames - approach_frames - grasp_frames - release_frames - retreat_frames);
  std::vector<std::pair<Phase, int>> timeline = {{Phase::kApproach, approach_frames},
                                                 {Phase::kGrasp, grasp_frames}};
  if (second) {
    timeline.emplace_back(Phase::kRegrasp,
                          std::max(6, static_cast<int>(rng.Uniform(0.25, 0.35) * num_frames)));
  }
  timeline.insert(timeline.end(), {{Phase::kHold, hold_frames},
                                   {Phase::kRelease, release_frames},
                                   {Phase::kRetreat, retreat_frames}});
  int total = 0;
  for (const auto& [phase, frames] : timeline) {
    out.phases.push_back(phase);
    out.phase_starts.push_back(total);
    total += frames;
  }

  // The object in the world: at rest, carried during the hold (lifted, then transported and
  // turned), at rest again.
  const bool from_below = out.grasp == GraspType::kPalmSupport;
  // The object's frame of the right hand's scene: mirrored for a left hand.
  const Vec3d normal_world_side = out.side == Side::kLeft
                                      ? Vec3d(-normal_obj.x(), normal_obj.y(), normal_obj.z())
                                      : normal_obj;
  const Eigen::Quaterniond q_world_start =
      from_below ? (Eigen::Quaterniond(Eigen::AngleAxisd(rng.Uniform(0.0, 2.0 * kPi),
                                                         Vec3d::UnitZ())) *
                    Eigen::Quaterniond::FromTwoVectors(normal_world_side, -Vec3d::UnitZ()))
                       .normalized()
                 : RandomRotation(rng);
  const Vec3d t_world_start(rng.Uniform(-0.3, 0.3), rng.Uniform(-0.3, 0.3), rng.Uniform(0.6, 1.0));
  const Vec3d rotation_axis = from_below ? Vec3d::UnitZ() : RandomDirection(rng);
  const Vec3d wobble_axis = from_below ? Vec3d::UnitZ() : RandomDirection(rng);
  const double rotation_rad = rng.Uniform(0.2, 1.0) * o.max_hold_rotation_rad;
  const double wobble_rad = rng.Uniform(0.0, 0.3) * o.max_hold_rotation_rad;
  const double lift_m = rng.Uniform(o.min_lift_m, o.max_lift_m);
  Vec3d transport = rng.Uniform(0.2, 1.0) * o.max_hold_translation_m * RandomDirection(rng);
  if (from_below) transport.z() = 0.0;

  const auto along = [](const std::vector<HandParams>& closing, double u) {
    const double x = std::clamp(u, 0.0, 1.0) * static_cast<double>(closing.size() - 1);
    const auto i = std::min(static_cast<std::size_t>(x), closing.size() - 1);
    const std::size_t j = std::min(i + 1, closing.size() - 1);
    return Blend(closing[i], closing[j], x - static_cast<double>(i));
  };
  // The regrasp's hand at `u` in [0, 1]: the first grasp opens over its first 30 %, the open hand
  // moves to the second pre-shape over the next 40 %, the second grasp closes over the last 30 %.
  const auto regrasping = [&](double u) {
    if (u < 0.3) return along(first->closing, 1.0 - u / 0.3);
    if (u < 0.7) {
      const double f = (u - 0.3) / 0.4;
      return Shifted(Blend(first->closing.front(), path.front(), MinJerk(f)),
                     std::sin(kPi * f) * transit_lift);
    }
    return along(path, (u - 0.7) / 0.3);
  };

  out.frames.resize(static_cast<std::size_t>(total));
  std::size_t k = 0;
  for (int i = 0; i < total; ++i) {
    while (k + 1 < timeline.size() && i >= out.phase_starts[k + 1]) ++k;
    const double u = static_cast<double>(i - out.phase_starts[k] + 1) / timeline[k].second;
    HandParams h = path.back();
    double hold_u = 0.0;
    switch (timeline[k].first) {
      case Phase::kApproach:
        h = Shifted(first->closing.front(),
                    approach_m * (1.0 - MinJerk(static_cast<double>(i) / approach_frames)) *
                        approach_dir);
        break;
      case Phase::kGrasp:
        h = along(first->closing, u);
        break;
      case Phase::kRegrasp:
        h = regrasping(u);
        break;
      case Phase::kHold:
        hold_u = u;
        break;
      case Phase::kRelease:
        hold_u = 1.0;
        h = along(path, 1.0 - u);
        break;
      case Phase::kRetreat:
        hold_u = 1.0;
        h = Shifted(path.front(), retreat_m * MinJerk(u) * retreat_dir);
        break;
    }
    if (out.side == Side::kLeft) h = Mirrored(h);
    if (timeline[k].first == Phase::kHold && i == out.phase_starts[k]) out.hand_in_obj = h;

    // The carry: the lift over the first 40 % of the hold, the transport and the turn over the
    // last 75 %.
    const double lift = MinJerk(hold_u / 0.4);
    const double s = MinJerk((hold_u - 0.25) / 0.75);
    const double bump = std::pow(std::sin(kPi * s), 2);
    const Eigen::Quaterniond q_world_object =
        (Eigen::AngleAxisd(s * rotation_rad, rotation_axis) *
         Eigen::AngleAxisd(bump * wobble_rad, wobble_axis) * q_world_start)
            .normalized();
    const Vec3d t_world_object = t_world_start + lift * lift_m * Vec3d::UnitZ() + s * transport;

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
