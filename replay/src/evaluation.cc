#include "toch/replay/evaluation.h"

#include <stdexcept>
#include <string>

namespace toch::replay {
namespace {

int SideIndex(Side side) { return side == Side::kRight ? 0 : 1; }

int CountContacts(const std::vector<uint8_t>& contact) {
  int n = 0;
  for (uint8_t c : contact) n += c != 0;
  return n;
}

}  // namespace

void PhaseScores::Add(const PhaseScores& other) {
  mpjpe_mm.Add(other.mpjpe_mm);
  ciou_pct.Add(other.ciou_pct);
  pen_mm.Add(other.pen_mm);
}

void SequenceScores::Add(const SequenceScores& other) {
  for (const auto& [phase, scores] : other.phases) phases[phase].Add(scores);
  mpjpe_mm.Add(other.mpjpe_mm);
  mpvpe_mm.Add(other.mpvpe_mm);
  iv_cm3.Add(other.iv_cm3);
  ciou_pct.Add(other.ciou_pct);
  pen_mm.Add(other.pen_mm);
  accel_mm.Add(other.accel_mm);
}

Status SequenceScoreOptions::Validate() const {
  if (iv_frame_stride < 1) {
    return ViolatedConstraint("SequenceScoreOptions::iv_frame_stride", iv_frame_stride, ">= 1");
  }
  if (num_contact_points < 1) {
    return ViolatedConstraint("SequenceScoreOptions::num_contact_points", num_contact_points,
                              ">= 1");
  }
  if (Status s = iv.Validate(); !s.ok()) return s;
  if (Status s = contact.Validate(); !s.ok()) return s;
  return field.Validate();
}

SequenceScorer::SequenceScorer(const HandModel& model, const RayDevice& device, const Mesh& object,
                               const std::vector<transports::FrameMsg>& clean,
                               const SequenceScoreOptions& options)
    : model_(model), device_(device), object_(object), options_(options) {
  if (Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  if (clean.empty()) throw std::invalid_argument("SequenceScorer: the clean stream is empty");
  if (object.num_faces() == 0)
    throw std::invalid_argument("SequenceScorer: the object has no faces");
  samples_ = SampleSurface(object_, options_.num_contact_points, options_.sample_seed);
  clean_.reserve(clean.size());
  int best = 0;
  for (std::size_t t = 0; t < clean.size(); ++t) {
    Clean c;
    c.hand = model_.Pose(clean[t].hand);
    c.T_object_world = transports::ToIsometry(clean[t].object).inverse();
    clean_.push_back(std::move(c));
    const Points3f hand_obj = InObject(clean_.back().hand.vertices, static_cast<int>(t));
    clean_.back().contact = ContactMap(
        Computer(clean[t].hand.side).Compute(samples_.points, samples_.normals, hand_obj),
        options_.contact);
    const int n = CountContacts(clean_.back().contact);
    if (n > best) {
      best = n;
      showcase_frame_ = static_cast<int>(t);
    }
  }
}

SequenceScorer::~SequenceScorer() = default;

const std::vector<uint8_t>& SequenceScorer::showcase_clean_contact() const {
  static const std::vector<uint8_t> kNone;
  return showcase_frame_ ? clean_[static_cast<std::size_t>(*showcase_frame_)].contact : kNone;
}

FieldComputer& SequenceScorer::Computer(Side side) {
  std::unique_ptr<FieldComputer>& computer = computers_[SideIndex(side)];
  if (!computer) {
    const Mesh hand = model_.Template(side);
    computer = std::make_unique<FieldComputer>(device_, object_, hand.faces, hand.vertices,
                                               options_.field);
  }
  return *computer;
}

Points3f SequenceScorer::InObject(const Points3f& vertices_world, int t) const {
  const Eigen::Isometry3f T = clean_[static_cast<std::size_t>(t)].T_object_world.cast<float>();
  Points3f out(vertices_world.rows(), 3);
  for (Eigen::Index i = 0; i < vertices_world.rows(); ++i) {
    out.row(i) = (T * Vec3f(vertices_world.row(i).transpose())).transpose();
  }
  return out;
}

FrameScore SequenceScorer::ScoreFrame(const HandParams& hand_world, int t, bool with_iv) {
  if (t < 0 || t >= num_frames()) {
    throw std::invalid_argument("SequenceScorer::ScoreFrame: frame " + std::to_string(t) +
                                " is outside [0, " + std::to_string(num_frames()) + ")");
  }
  const Clean& clean = clean_[static_cast<std::size_t>(t)];
  FrameScore s;
  s.hand = model_.Pose(hand_world);
  s.mpjpe_mm = MpjpeMm(s.hand.keypoints, clean.hand.keypoints);
  s.mpvpe_mm = MpvpeMm(s.hand.vertices, clean.hand.vertices);
  s.vertices_in_object = InObject(s.hand.vertices, t);
  FieldComputer& computer = Computer(hand_world.side);
  s.contact = ContactMap(computer.Compute(samples_.points, samples_.normals, s.vertices_in_object),
                         options_.contact);
  s.ciou_pct = ContactIouPercent(s.contact, clean.contact);
  // `Compute` left the hand's scene at `vertices_in_object`.
  if (with_iv)
    s.iv_cm3 = IntersectionVolumeCm3(computer.object_scene(), computer.hand_scene(), options_.iv);
  s.pen_mm = ComputePenetrationDepth(s.vertices_in_object, computer.object_scene()).max_mm;
  return s;
}

SequenceScores SequenceScorer::Score(const std::vector<HandParams>& hands_world,
                                     const std::vector<Phase>& frame_phases) {
  if (hands_world.size() != clean_.size()) {
    throw std::invalid_argument("SequenceScorer::Score: " + std::to_string(hands_world.size()) +
                                " hands for " + std::to_string(clean_.size()) + " clean frames");
  }
  if (!frame_phases.empty() && frame_phases.size() != clean_.size()) {
    throw std::invalid_argument("SequenceScorer::Score: " + std::to_string(frame_phases.size()) +
                                " phases for " + std::to_string(clean_.size()) + " clean frames");
  }
  SequenceScores scores;
  std::vector<Points3d> pred_keypoints, clean_keypoints;
  pred_keypoints.reserve(clean_.size());
  clean_keypoints.reserve(clean_.size());
  const auto stride = static_cast<std::size_t>(options_.iv_frame_stride);
  const auto add = [](MetricMean& m, double v) {
    m.sum += v;
    ++m.count;
  };
  for (std::size_t t = 0; t < clean_.size(); ++t) {
    FrameScore s = ScoreFrame(hands_world[t], static_cast<int>(t), t % stride == 0);
    add(scores.mpjpe_mm, s.mpjpe_mm);
    add(scores.mpvpe_mm, s.mpvpe_mm);
    if (s.ciou_pct) add(scores.ciou_pct, *s.ciou_pct);
    if (s.iv_cm3) add(scores.iv_cm3, *s.iv_cm3);
    add(scores.pen_mm, s.pen_mm);
    if (!frame_phases.empty()) {
      PhaseScores& phase = scores.phases[PhaseName(frame_phases[t])];
      add(phase.mpjpe_mm, s.mpjpe_mm);
      if (s.ciou_pct) add(phase.ciou_pct, *s.ciou_pct);
      add(phase.pen_mm, s.pen_mm);
    }
    pred_keypoints.emplace_back(s.hand.keypoints);
    clean_keypoints.emplace_back(clean_[t].hand.keypoints);
    if (showcase_frame_ && static_cast<int>(t) == *showcase_frame_) {
      scores.showcase_contact = std::move(s.contact);
    }
  }
  if (clean_.size() >= 3) {
    const auto weight = static_cast<std::int64_t>(clean_.size() - 2);
    scores.accel_mm.sum = AccelerationErrorMmPerFrameSq(pred_keypoints, clean_keypoints) *
                          static_cast<double>(weight);
    scores.accel_mm.count = weight;
  }
  return scores;
}

}  // namespace toch::replay
