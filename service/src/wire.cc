#include "toch/service/wire.h"

#include <algorithm>

namespace toch::service {

filter::StreamFrame ToStreamFrame(const transports::FrameMsg& m) {
  filter::StreamFrame f;
  f.stream = m.stream;
  f.seq = m.seq;
  f.t_ns = m.t_ns;
  f.hand = m.hand;
  f.observation = m.observation;
  f.return_vertices = m.return_vertices;
  f.object_id = m.object.id;
  if (m.has_object()) f.T_world_object = transports::ToIsometry(m.object);
  return f;
}

filter::TrackedFrame ToTrackedFrame(const transports::FrameMsg& m) {
  filter::TrackedFrame f;
  f.hand = m.hand;
  if (m.has_object()) f.T_world_object = transports::ToIsometry(m.object);
  f.t_ns = m.t_ns;
  return f;
}

namespace {

transports::RefineStatus ToWire(filter::FrameStatus status) {
  switch (status) {
    case filter::FrameStatus::kRefined:
      return transports::RefineStatus::kRefined;
    case filter::FrameStatus::kDegraded:
      return transports::RefineStatus::kDegraded;
    case filter::FrameStatus::kPassthrough:
      return transports::RefineStatus::kPassthrough;
  }
  return transports::RefineStatus::kPassthrough;
}

}  // namespace

transports::RefinedMsg ToRefinedMsg(const filter::RefinedFrame& f, const WireTimes& wire) {
  transports::RefinedMsg m;
  m.stream = f.stream;
  m.seq = f.seq;
  m.t_ns = f.t_ns;
  m.hand = f.hand;
  m.keypoints = f.keypoints;
  m.keypoint_order = f.keypoint_order;
  m.vertices = f.vertices;
  m.contact.num_points = static_cast<std::uint32_t>(f.contact_points);
  m.contact.in_contact = f.contact_points > 0;
  std::copy(f.finger_contact.begin(), f.finger_contact.end(), m.contact.fingers.begin());
  m.status = ToWire(f.status);
  if (f.status == filter::FrameStatus::kPassthrough) {
    m.reason = filter::PassthroughReasonName(f.passthrough_reason);
  } else if (f.status == filter::FrameStatus::kDegraded && f.fit_status) {
    m.reason = FitStatusName(*f.fit_status);
  }
  m.latency.decode_ns = wire.decode_ns;
  m.latency.queue_ns = wire.queue_ns;
  m.latency.field_ns = f.times.field_ns;
  m.latency.network_ns = f.times.network_ns;
  m.latency.fit_ns = f.times.observation_ns + f.times.fit_ns;
  m.latency.total_ns = wire.decode_ns + wire.queue_ns + f.times.total_ns;
  return m;
}

transports::RefinedMsg EchoedMsg(const filter::StreamFrame& m, std::string_view reason,
                                 const WireTimes& wire, std::int64_t total_ns) {
  transports::RefinedMsg out;
  out.stream = m.stream;
  out.seq = m.seq;
  out.t_ns = m.t_ns;
  out.hand = m.hand;
  if (m.observation && m.observation->kind == HandObservation::Kind::kKeypoints) {
    out.keypoints = m.observation->keypoints;
    out.keypoint_order = m.observation->order;
  } else if (m.observation) {
    out.vertices = m.observation->vertices;
  }
  out.status = transports::RefineStatus::kPassthrough;
  out.reason = reason;
  out.latency.decode_ns = wire.decode_ns;
  out.latency.queue_ns = wire.queue_ns;
  out.latency.total_ns = total_ns;
  return out;
}

filter::StageTimes ToStageTimes(const transports::StageLatenciesNs& l) {
  filter::StageTimes t;
  t.field_ns = l.field_ns;
  t.network_ns = l.network_ns;
  t.fit_ns = l.fit_ns;
  t.total_ns = l.total_ns;
  return t;
}

}  // namespace toch::service
