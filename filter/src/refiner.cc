#include "toch/filter/refiner.h"

#include <algorithm>
#include <stdexcept>

#include "toch/core/mesh_repair.h"
#include "toch/core/mirror.h"
#include "toch/core/template_map.h"
#include "toch/filter/network_hand.h"

namespace toch::filter {
namespace {

using Clock = std::chrono::steady_clock;

/// Whether `field` has a correspondence within `distance_m` of the object (|d| at most that).
bool HasCorrespondenceWithin(const TochField& field, double distance_m) {
  for (int i = 0; i < field.size(); ++i) {
    if (field.c[i] && std::abs(field.d(i)) <= distance_m) return true;
  }
  return false;
}

std::int64_t NanosSince(Clock::time_point start) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - start).count();
}

/// The finger of each template vertex by its dominant skinning joint, in the order thumb, index,
/// middle, ring, pinky; -1 for the palm.
std::vector<int> FingerOfVertices(const HandModel& model) {
  // MANO joint -> finger: 0 palm; 1-3 index; 4-6 middle; 7-9 pinky; 10-12 ring; 13-15 thumb.
  constexpr int kFingerOfJoint[kNumJoints] = {-1, 1, 1, 1, 2, 2, 2, 4, 4, 4, 3, 3, 3, 0, 0, 0};
  std::vector<int> finger(static_cast<size_t>(model.num_vertices()));
  for (int v = 0; v < model.num_vertices(); ++v) {
    int joint;
    model.data().weights.row(v).maxCoeff(&joint);
    finger[v] = kFingerOfJoint[joint];
  }
  return finger;
}

Status Positive(const char* name, std::int64_t value) {
  if (value > 0) return Status::Ok();
  return ViolatedConstraint(std::string("RefinerOptions::") + name, value,
                            std::string(name) + " > 0");
}

}  // namespace

std::string_view PassthroughReasonName(PassthroughReason reason) {
  switch (reason) {
    case PassthroughReason::kNone:
      return "";
    case PassthroughReason::kWarmup:
      return "warmup";
    case PassthroughReason::kNoObject:
      return "no_object";
    case PassthroughReason::kUnknownObject:
      return "unknown_object";
  }
  return "";
}

std::string_view FrameStatusName(FrameStatus status) {
  switch (status) {
    case FrameStatus::kRefined:
      return "refined";
    case FrameStatus::kPassthrough:
      return "passthrough";
    case FrameStatus::kDegraded:
      return "degraded";
  }
  return "unknown";
}

std::string StatusLabel(const RefinedFrame& frame) {
  std::string label(FrameStatusName(frame.status));
  if (frame.status == FrameStatus::kDegraded && frame.fit_status) {
    label += " (" + std::string(FitStatusName(*frame.fit_status)) + ")";
  }
  return label;
}

void ObjectLibrary::Add(const std::string& id, const Mesh& mesh, int num_points,
                        std::uint64_t seed) {
  auto entry = std::make_shared<Entry>();
  entry->mesh = mesh;
  PrepareObjectMesh(entry->mesh, "object '" + id + "'");
  entry->samples = SampleSurface(entry->mesh, num_points, seed);
  entry->scene = std::make_shared<const RayScene>(*device_, entry->mesh);
  entry->mirrored_scene = std::make_shared<const RayScene>(*device_, MirroredMesh(entry->mesh));
  const std::lock_guard<std::mutex> lock(mutex_);
  entries_[id] = std::move(entry);
}

std::shared_ptr<const ObjectLibrary::Entry> ObjectLibrary::Find(const std::string& id) const {
  const std::lock_guard<std::mutex> lock(mutex_);
  const auto it = entries_.find(id);
  return it == entries_.end() ? nullptr : it->second;
}

std::size_t ObjectLibrary::size() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return entries_.size();
}

RefinerModels RefinerModels::Load(const RefinerOptions& options) {
  RefinerModels models;
  if (options.denoise && options.lookahead == 0) {
    models.streaming = DenoiserWeights::Load(options.streaming_weights, options.denoiser);
  } else if (options.denoise) {
    models.offline = DenoiserWeights::Load(options.offline_weights, options.denoiser);
  }
  return models;
}

Status RefinerOptions::Validate() const {
  if (Status s = Positive("window", window); !s.ok()) return s;
  if (warmup_frames < 0 || warmup_frames >= window) {
    return ViolatedConstraint("RefinerOptions::warmup_frames", warmup_frames,
                              "0 <= warmup_frames < window");
  }
  if (lookahead < 0 || lookahead >= window) {
    return ViolatedConstraint("RefinerOptions::lookahead", lookahead, "0 <= lookahead < window");
  }
  if (lookahead > 0 && !denoise) {
    return Status::Error(
        "RefinerOptions::denoise = false. Violated constraint: lookahead 0 (lookahead needs the "
        "offline denoiser)");
  }
  if (lookahead > 0 && offline_weights.empty()) {
    return Status::Error(
        "RefinerOptions::offline_weights is empty. Violated constraint: "
        "lookahead > 0 needs the offline model's weights");
  }
  if (Status s = Positive("max_gap_ns", max_gap_ns); !s.ok()) return s;
  if (!(contact_threshold >= 0.0 && contact_threshold <= 1.0)) {
    return ViolatedConstraint("RefinerOptions::contact_threshold", contact_threshold,
                              "0 <= contact_threshold <= 1");
  }
  if (!(contact_distance_m >= 0.0)) {
    return ViolatedConstraint("RefinerOptions::contact_distance_m", contact_distance_m,
                              "contact_distance_m >= 0");
  }
  if (Status s = field.Validate(); !s.ok()) return s;
  if (Status s = denoiser.Validate(); !s.ok()) return s;
  if (Status s = smoothing.Validate(); !s.ok()) return s;
  if (Status s = free_hand_smoothing.Validate(); !s.ok()) return s;
  if (!(contact_cutoff_scale > 0.0 && contact_cutoff_scale <= 1.0)) {
    return ViolatedConstraint("RefinerOptions::contact_cutoff_scale", contact_cutoff_scale,
                              "0 < contact_cutoff_scale <= 1");
  }
  if (Status s = observation.Validate(); !s.ok()) return s;
  if (Status s = fusion.Validate(); !s.ok()) return s;
  if (Status s = bound.Validate(); !s.ok()) return s;
  if (Status s = gate.Validate(); !s.ok()) return s;
  return fitter.Validate();
}

/// The current object as this stream sees it: mirrored for a left hand.
struct Refiner::ObjectState {
  std::string id;
  /// The library's entry it was built from: another one under the same id is a new object.
  std::shared_ptr<const ObjectLibrary::Entry> entry;
  bool mirrored = false;
  Points3f points;
  Points3f normals;
  std::unique_ptr<FieldComputer> computer;
};

/// One side's hand model, with what fits it and carries its `y` to the network.
struct Refiner::HandState {
  /// `network` is null without a denoiser: the field stays on the hand's own template.
  HandState(const HandModel& hand, const RayDevice& device, const FitterOptions& fitter_options,
            const NetworkOptions* network, const HandSet& hands)
      : model(hand),
        fitter(hand, device, fitter_options),
        template_scene(device, hand.Template()),
        template_finger(FingerOfVertices(hand)),
        to_network(network ? NetworkTemplateMap(device, *network, hand, hands)
                           : TemplateMap(device, hand, hand)) {}

  const HandModel& model;
  Fitter fitter;
  RayScene template_scene;
  std::vector<int> template_finger;
  TemplateMap to_network;
};

Refiner::Refiner(const HandSet& hands, const RayDevice& device, const ObjectLibrary& objects,
                 const RefinerOptions& options)
    : Refiner(hands, device, objects, options,
              options.Validate().ok() ? RefinerModels::Load(options) : RefinerModels{}) {}

Refiner::Refiner(const HandSet& hands, const RayDevice& device, const ObjectLibrary& objects,
                 const RefinerOptions& options, const RefinerModels& models)
    : hands_(hands),
      device_(device),
      objects_(objects),
      options_(options),
      smoother_(options.smoothing),
      free_smoother_(options.free_hand_smoothing),
      observation_fitter_(hands, options.observation) {
  if (Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  if (options.denoise && options.lookahead == 0) {
    if (!models.streaming) {
      throw std::invalid_argument(
          "Refiner: RefinerModels::streaming is null but the options "
          "denoise with lookahead 0; load it with RefinerModels::Load");
    }
    streaming_ = std::make_unique<StreamingDenoiser>(models.streaming, options.denoiser);
  } else if (options.denoise) {
    if (!models.offline) {
      throw std::invalid_argument(
          "Refiner: RefinerModels::offline is null but the options "
          "denoise with lookahead > 0; load it with RefinerModels::Load");
    }
    offline_ = std::make_unique<OfflineDenoiser>(models.offline, options.denoiser);
  }
  hand_ = &HandFor(Side::kRight);  // Checks the weights against the hand at once.
}

Refiner::HandState& Refiner::HandFor(Side side) {
  const int i = side == Side::kLeft && hands_.has_left_model() ? 1 : 0;
  if (!hand_state_[i]) {
    const NetworkOptions* network = streaming_ ? &streaming_->network()
                                    : offline_ ? &offline_->network()
                                               : nullptr;
    hand_state_[i] =
        std::make_unique<HandState>(hands_.For(side), device_, options_.fitter, network, hands_);
  }
  return *hand_state_[i];
}

Refiner::~Refiner() = default;

void Refiner::Reset() {
  window_.clear();
  smoother_.Reset();
  free_smoother_.Reset();
  jitter_.Reset();
  last_contact_points_ = 0;
  if (streaming_) streaming_->Reset();
}

std::vector<RefinedFrame> Refiner::Push(const StreamFrame& input) {
  Slot slot;
  slot.arrival = Clock::now();
  const bool gap =
      last_t_ns_ && (input.t_ns <= *last_t_ns_ || input.t_ns - *last_t_ns_ > options_.max_gap_ns);
  if (gap) observation_fitter_.Reset();
  slot.frame = input;
  StreamFrame& frame = slot.frame;
  if (frame.observation) {
    const auto start = Clock::now();
    frame.hand = observation_fitter_.Fit(*frame.observation, input.hand.side, input.hand.betas);
    slot.times.observation_ns = NanosSince(start);
  }
  const std::shared_ptr<const ObjectLibrary::Entry> entry = objects_.Find(frame.object_id);
  if (entry == nullptr) {
    return PassThrough(
        frame, slot.arrival, slot.times.observation_ns,
        frame.object_id.empty() ? PassthroughReason::kNoObject : PassthroughReason::kUnknownObject);
  }
  slot.object_frame = ObjectFrame(frame.hand.side, frame.T_world_object);
  const bool mirrored = slot.object_frame.mirrored();
  HandState& hand = HandFor(frame.hand.side);
  const HandModel& model = hand.model;

  std::vector<RefinedFrame> out;
  const bool same_object = object_ && object_->id == frame.object_id && object_->entry == entry &&
                           object_->mirrored == mirrored;
  if (!window_.empty() && (!same_object || gap)) {
    out = Flush();  // Frames held for lookahead end with their window.
    ++num_resets_;
    Reset();
  }
  last_t_ns_ = frame.t_ns;
  hand_ = &hand;
  if (!same_object) {
    smoother_.Reset();  // It may hold the hand in another object's frame.
    jitter_.Reset();
    auto state = std::make_unique<ObjectState>();
    state->id = frame.object_id;
    state->entry = entry;
    state->mirrored = mirrored;
    const std::shared_ptr<const RayScene>& scene = entry->Scene(mirrored);
    SurfaceSamples samples = slot.object_frame.ObjectSamples(entry->samples);
    state->points = std::move(samples.points);
    state->normals = std::move(samples.normals);
    state->computer = std::make_unique<FieldComputer>(device_, scene, model.data().faces,
                                                      model.data().v_template, options_.field);
    ObjectGeometry geometry =
        ObjectGeometry::FromPoints(scene->mesh(), state->points, state->normals);
    if (streaming_) streaming_->SetObject(geometry);
    object_geometry_ = std::move(geometry);
    object_ = std::move(state);
  }

  slot.observed = slot.object_frame.HandToObject(model, frame.hand);
  slot.tracked = slot.observed;
  jitter_.Add(slot.observed);
  const std::optional<JitterEstimate> jitter = jitter_.Estimate(3);
  if (fuses() && jitter) {
    slot.network_share = NetworkShare(SurfaceNoise(*jitter, options_.fusion), options_.fusion);
  }
  const CorrectionBoundOptions& bound = options_.bound;
  const double surface_noise =
      jitter ? SurfaceNoise(*jitter, bound.wrist_lever_m, bound.finger_lever_m) : 0.0;
  slot.allowed_correction_m = AllowedCorrection(surface_noise, bound);
  slot.gate_m = options_.gate.enabled && jitter ? GateDistance(surface_noise, options_.gate)
                                                : hand.fitter.options().correspondence_gate_m;
  if (options_.smooth) {
    // The window's newest slot is the previous frame's (none after a reset).
    const bool in_contact =
        last_contact_points_ > 0 && !window_.empty() && window_.back().near_object;
    slot.observed = smoother_.Filter(slot.observed, frame.t_ns,
                                     in_contact ? options_.contact_cutoff_scale : 1.0);
  }
  const auto field_start = Clock::now();
  const Points3f hand_in_obj = model.Pose(slot.observed).vertices;
  slot.noisy = object_->computer->Compute(object_->points, object_->normals, hand_in_obj);
  slot.near_object = slot.gate_m <= 0.0 || HasCorrespondenceWithin(slot.noisy, slot.gate_m);
  if (fuses() && !slot.near_object) slot.network_share = 0.0;
  if (fuses() && !hand.to_network.identity()) slot.own_template = slot.noisy;
  CarryToNetwork(hand.to_network, slot.noisy);
  slot.times.field_ns = NanosSince(field_start);
  slot.index_since_reset = window_.empty() ? 1 : window_.back().index_since_reset + 1;
  Step(std::move(slot));
  for (RefinedFrame& f : ready_) out.push_back(std::move(f));
  ready_.clear();
  return out;
}

std::vector<RefinedFrame> Refiner::PassThrough(const StreamFrame& frame, Clock::time_point arrival,
                                               std::int64_t observation_ns,
                                               PassthroughReason reason) {
  std::vector<RefinedFrame> out;
  const bool gap =
      last_t_ns_ && (frame.t_ns <= *last_t_ns_ || frame.t_ns - *last_t_ns_ > options_.max_gap_ns);
  if (object_ || gap) {
    if (!window_.empty()) {
      out = Flush();  // Frames held for lookahead end with their window.
      ++num_resets_;
    }
    Reset();
    object_.reset();
  }
  last_t_ns_ = frame.t_ns;
  RefinedFrame passed;
  passed.stream = frame.stream;
  passed.seq = frame.seq;
  passed.t_ns = frame.t_ns;
  passed.status = FrameStatus::kPassthrough;
  passed.passthrough_reason = reason;
  passed.hand = options_.smooth ? free_smoother_.Filter(frame.hand, frame.t_ns) : frame.hand;
  passed.times.observation_ns = observation_ns;
  AddPoints(frame, passed);
  passed.times.total_ns = NanosSince(arrival);
  out.push_back(std::move(passed));
  return out;
}

void Refiner::Step(Slot slot) {
  window_.push_back(std::move(slot));
  while (static_cast<int>(window_.size()) > options_.window) window_.pop_front();
  if (!options_.denoise) {
    Slot& current = window_.back();
    ready_.push_back(Finish(current, DenoisedField::FromField(current.noisy)));
    return;
  }
  if (streaming_) {
    Slot& current = window_.back();
    const auto start = Clock::now();
    const DenoisedField denoised = streaming_->Step(current.noisy);
    current.times.network_ns = NanosSince(start);
    ready_.push_back(Finish(current, denoised));
    return;
  }
  // Lookahead: the frame `lookahead` before the newest is due, with the whole window as context.
  const int due = static_cast<int>(window_.size()) - 1 - options_.lookahead;
  if (due < 0 || window_[due].output) return;
  std::vector<FieldFrame> fields;
  for (const Slot& s : window_) fields.push_back(s.noisy);
  const auto start = Clock::now();
  std::vector<DenoisedField> denoised = offline_->Run(object_geometry_, fields);
  window_[due].times.network_ns = NanosSince(start);
  ready_.push_back(Finish(window_[due], denoised[due]));
}

std::vector<RefinedFrame> Refiner::Flush() {
  std::vector<RefinedFrame> out;
  if (!offline_ || window_.empty()) return out;
  std::vector<FieldFrame> fields;
  for (const Slot& s : window_) fields.push_back(s.noisy);
  std::vector<DenoisedField> denoised;
  for (size_t i = 0; i < window_.size(); ++i) {
    if (window_[i].output) continue;
    if (denoised.empty()) {
      const auto start = Clock::now();
      denoised = offline_->Run(object_geometry_, fields);
      window_[i].times.network_ns = NanosSince(start);
    }
    out.push_back(Finish(window_[i], denoised[i]));
  }
  return out;
}

RefinedFrame Refiner::Finish(Slot& slot, const DenoisedField& network_field) {
  // `y` back on the stream's own template, where the network's hand is another model. Only the
  // points that can count as correspondences are carried.
  DenoisedField carried;
  if (!hand_->to_network.identity()) {
    carried = network_field;
    CarryFromNetwork(
        hand_->to_network,
        static_cast<float>(std::min(options_.contact_threshold, options_.fitter.contact_threshold)),
        carried);
  }
  const DenoisedField& network = hand_->to_network.identity() ? network_field : carried;
  DenoisedField fused;
  if (fuses()) {
    const TochField& observed = hand_->to_network.identity() ? slot.noisy : slot.own_template;
    fused = FuseFields(DenoisedField::FromField(observed), network, slot.network_share);
  }
  const DenoisedField& denoised = fuses() ? fused : network;
  RefinedFrame out;
  // Without a denoiser `network_field` is the observed field itself.
  out.network_share = options_.denoise ? slot.network_share : 0.0;
  out.stream = slot.frame.stream;
  out.seq = slot.frame.seq;
  out.t_ns = slot.frame.t_ns;

  // The previous outputs of this window, for the warm start, smoothness and acceleration.
  FitHistory history;
  for (const Slot& s : window_) {
    if (&s == &slot) break;
    if (!s.output) continue;
    history.before_previous = history.previous;
    history.previous = s.output;
  }

  HandParams result = slot.observed;
  if (slot.index_since_reset <= options_.warmup_frames) {
    out.status = FrameStatus::kPassthrough;
    out.passthrough_reason = PassthroughReason::kWarmup;
  } else {
    PredictedField predicted;
    predicted.points = object_->points;
    predicted.normals = object_->normals;
    predicted.contact_probability = denoised.c_prob;
    predicted.distance = denoised.d;
    predicted.hand_points = denoised.y;
    const auto start = Clock::now();
    const FitResult fit = hand_->fitter.Fit(predicted, slot.observed, history,
                                            &object_->computer->object_scene(), slot.gate_m);
    slot.times.fit_ns = NanosSince(start);
    out.fit_iterations = fit.iterations;
    out.correspondence_gate_m = slot.gate_m;
    out.fit_status = fit.status;
    out.fit_cpu_time_ran_out = fit.cpu_time_ran_out;
    if (fit.status != FitStatus::kDiverged) {
      result = fit.params;
      if (options_.bound.enabled) {
        const BoundedCorrection bounded = BoundCorrection(hand_->fitter.skinning(), slot.tracked,
                                                          fit.params, slot.allowed_correction_m);
        result = bounded.hand;
        out.correction_scale = bounded.scale;
      }
    }
    out.status = fit.usable() ? FrameStatus::kRefined : FrameStatus::kDegraded;
  }
  slot.output = result;

  for (int i = 0; i < denoised.size(); ++i) {
    if (denoised.c_prob(i) < options_.contact_threshold ||
        std::abs(denoised.d(i)) > options_.contact_distance_m) {
      continue;
    }
    ++out.contact_points;
    const auto closest = hand_->template_scene.Closest(denoised.y.row(i).transpose());
    if (!closest) continue;
    const int finger = hand_->template_finger[hand_->model.data().faces(closest->face, 0)];
    if (finger >= 0) out.finger_contact[finger] = true;
  }

  last_contact_points_ = out.contact_points;
  // `result` is the fit's, converged or the best point of one that ran out of budget (fitter.h),
  // unless the fit diverged or none ran.
  if (out.fit_status && *out.fit_status != FitStatus::kDiverged) {
    out.hand = slot.object_frame.HandToWorld(hand_->model, result);
  } else {
    out.hand = slot.frame.hand;  // The tracker's own frame, bit for bit.
  }
  AddPoints(slot.frame, out);
  slot.times.total_ns = NanosSince(slot.arrival);
  out.times = slot.times;
  return out;
}

void Refiner::AddPoints(const StreamFrame& frame, RefinedFrame& out) const {
  const bool keypoints =
      frame.observation && frame.observation->kind == HandObservation::Kind::kKeypoints;
  const bool vertices =
      frame.return_vertices ||
      (frame.observation && frame.observation->kind == HandObservation::Kind::kVertices);
  if (!keypoints && !vertices) return;
  PosedHand posed = hands_.For(out.hand.side).Pose(out.hand);
  if (keypoints) {
    out.keypoints = posed.keypoints;
    out.keypoint_order = frame.observation->order;
  }
  if (vertices) out.vertices = std::move(posed.vertices);
}

}  // namespace toch::filter
