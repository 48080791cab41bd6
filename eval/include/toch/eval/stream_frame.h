#pragma once

/// The wire's tracked frame as the refiner takes it, and the wire's stage latencies as the
/// refiner's: one conversion each, for the evaluator and every command. The object's pose
/// `q_wxyz`, `t` becomes `T_world_object` (the quaternion normalised); a frame without an object
/// keeps the identity and an empty `object_id`.

#include "toch/filter/refiner.h"
#include "toch/transports/messages.h"

namespace toch::eval {

inline filter::StreamFrame ToStreamFrame(const transports::FrameMsg& m) {
  filter::StreamFrame f;
  f.stream = m.stream;
  f.seq = m.seq;
  f.t_ns = m.t_ns;
  f.hand = m.hand;
  f.object_id = m.object.id;
  if (!m.has_object()) return f;
  const Eigen::Quaterniond q(m.object.q_wxyz[0], m.object.q_wxyz[1], m.object.q_wxyz[2],
                             m.object.q_wxyz[3]);
  f.T_world_object.linear() = q.normalized().toRotationMatrix();
  f.T_world_object.translation() = Eigen::Vector3d(m.object.t[0], m.object.t[1], m.object.t[2]);
  return f;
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
