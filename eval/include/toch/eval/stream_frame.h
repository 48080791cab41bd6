#pragma once

/// The wire's tracked frame as the refiner takes it, the refiner's answer as the wire's `refined`
/// message, and the wire's stage latencies as the refiner's: one conversion each, for the
/// evaluator and every command. The object's pose `q_wxyz`, `t` becomes `T_world_object` (the
/// quaternion normalised); a frame without an object keeps the identity and an empty
/// `object_id`. A hand observed as keypoints or vertices travels as it is, and so do the
/// answer's keypoints and vertices.

#include <algorithm>
#include <cstdint>

#include "toch/filter/refiner.h"
#include "toch/transports/messages.h"

namespace toch::eval {

inline filter::StreamFrame ToStreamFrame(const transports::FrameMsg& m) {
  filter::StreamFrame f;
  f.stream = m.stream;
  f.seq = m.seq;
  f.t_ns = m.t_ns;
  f.hand = m.hand;
  f.observation = m.observation;
  f.return_vertices = m.return_vertices;
  f.object_id = m.object.id;
  if (!m.has_object()) return f;
  const Eigen::Quaterniond q(m.object.q_wxyz[0], m.object.q_wxyz[1], m.object.q_wxyz[2],
                             m.object.q_wxyz[3]);
  f.T_world_object.linear() = q.normalized().toRotationMatrix();
  f.T_world_object.translation() = Eigen::Vector3d(m.object.t[0], m.object.t[1], m.object.t[2]);
  return f;
}

/// The refiner's answer on the wire; `decode_ns` is the time the frame's decoding took, which
/// `total` includes.
inline transports::RefinedMsg ToRefinedMsg(const filter::RefinedFrame& f, std::int64_t decode_ns) {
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
  m.status = f.status == filter::FrameStatus::kRefined    ? transports::RefineStatus::kRefined
             : f.status == filter::FrameStatus::kDegraded ? transports::RefineStatus::kDegraded
                                                          : transports::RefineStatus::kPassthrough;
  // The wire's `fit` counts both fits: the observed hand's and the correction's.
  m.latency = {decode_ns, f.times.field_ns, f.times.network_ns,
               f.times.observation_ns + f.times.fit_ns, decode_ns + f.times.total_ns};
  return m;
}

/// The stages `filter::StageLatencies` summarises (the wire's decode time is part of its total).
inline filter::StageTimes ToStageTimes(const transports::StageLatenciesNs& l) {
  filter::StageTimes t;
  t.field_ns = l.field_ns;
  t.network_ns = l.network_ns;
  t.fit_ns = l.fit_ns;
  t.total_ns = l.total_ns;
  return t;
}

}  // namespace toch::eval
