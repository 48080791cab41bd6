#include "toch/replay/evaluation.h"

#include <sstream>
#include <stdexcept>
#include <string>

namespace toch::replay {
namespace {

Status Violated(const std::string& field, double value, const std::string& rule) {
  std::ostringstream s;
  s << "SequenceScoreOptions::" << field << " = " << value << ". Violated constraint: " << rule;
  return Status::Error(s.str());
}

Eigen::Isometry3d WorldFromObject(const transports::ObjectPose& pose) {
  const Eigen::Quaterniond q(pose.q_wxyz[0], pose.q_wxyz[1], pose.q_wxyz[2], pose.q_wxyz[3]);
  Eigen::Isometry3d T_world_object = Eigen::Isometry3d::Identity();
  T_world_object.linear() = q.normalized().toRotationMatrix();
  T_world_object.translation() = Eigen::Vector3d(pose.t[0], pose.t[1], pose.t[2]);
  return T_world_object;
}

int SideIndex(Side side) { return side == Side::kRight ? 0 : 1; }

int CountContacts(const std::vector<uint8_t>& contact) {
  int n = 0;
  for (uint8_t c : contact) n += c != 0;
  return n;
}

}  // namespace

void SequenceScores::Add(const SequenceScores& other) {
  mpjpe_mm.Add(other.mpjpe_mm);
  mpvpe_mm.Add(other.mpvpe_mm);
  iv_cm3.Add(other.iv_cm3);
  ciou_pct.Add(other.ciou_pct);
  pen_mm.Add(other.pen_mm);
  accel_mm.Add(other.accel_mm);
}

Status SequenceScoreOptions::Validate() const {
  if (iv_frame_stride < 1) return Violated("iv_frame_stride", iv_frame_stride, ">= 1");
  if (num_contact_points < 1) return Violated("num_contact_points", num_contact_points, ">= 1");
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
    c.T_object_world = WorldFromObject(clean[t].object).inverse();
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

SequenceScores SequenceScorer::Score(const std::vector<HandParams>& hands_world) {
  if (hands_world.size() != clean_.size()) {
    throw std::invalid_argument("SequenceScorer::Score: " + std::to_string(hands_world.size()) +
                                " hands for " + std::to_string(clean_.size()) + " clean frames");
  }
  SequenceScores scores;
  std::vector<Points3d> pred_keypoints, clean_keypoints;
  pred_keypoints.reserve(clean_.size());
  clean_keypoints.reserve(clean_.size());
  for (std::size_t t = 0; t < clean_.size(); ++t) {
    const Clean& clean = clean_[t];
    const PosedHand hand = model_.Pose(hands_world[t]);
    scores.mpjpe_mm.sum += MpjpeMm(hand.keypoints, clean.hand.keypoints);
    ++scores.mpjpe_mm.count;
    scores.mpvpe_mm.sum += MpvpeMm(hand.vertices, clean.hand.vertices);
    ++scores.mpvpe_mm.count;
    pred_keypoints.emplace_back(hand.keypoints);
    clean_keypoints.emplace_back(clean.hand.keypoints);

    const Points3f hand_obj = InObject(hand.vertices, static_cast<int>(t));
    FieldComputer& computer = Computer(hands_world[t].side);
    const std::vector<uint8_t> contact =
        ContactMap(computer.Compute(samples_.points, samples_.normals, hand_obj), options_.contact);
    if (const std::optional<double> iou = ContactIouPercent(contact, clean.contact)) {
      scores.ciou_pct.sum += *iou;
      ++scores.ciou_pct.count;
    }
    if (showcase_frame_ && static_cast<int>(t) == *showcase_frame_)
      scores.showcase_contact = contact;
    // `Compute` left the hand's scene at `hand_obj`.
    if (t % static_cast<std::size_t>(options_.iv_frame_stride) == 0) {
      scores.iv_cm3.sum +=
          IntersectionVolumeCm3(computer.object_scene(), computer.hand_scene(), options_.iv);
      ++scores.iv_cm3.count;
    }
    scores.pen_mm.sum += ComputePenetrationDepth(hand_obj, computer.object_scene()).max_mm;
    ++scores.pen_mm.count;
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
