#pragma once

/// The wire's tracked frame as the refiner takes it: one conversion for every command.

#include "toch/filter/refiner.h"
#include "toch/transports/messages.h"

namespace toch::app {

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

}  // namespace toch::app
