#pragma once

/// The one conversion between the wire's messages and the refiner's types, for the service, the
/// evaluator and every command.
///
/// - `FrameMsg` → `filter::StreamFrame`: the object's pose `q_wxyz`, `t` becomes
///   `T_world_object` (the quaternion normalised); a frame without an object keeps the identity
///   and an empty `object_id`. A hand observed as keypoints or vertices travels as it is.
/// - `FrameMsg` → `filter::TrackedFrame` (the offline refinement's input): the hand, the object's
///   pose as above, and the capture time.
/// - `filter::RefinedFrame` → `RefinedMsg`: the status and its reason (the passthrough's or the
///   fit's), the contact, the answer's keypoints and vertices, and the stage latencies. The
///   wire's `fit` counts both fits: the observed hand's and the correction's.
/// - The wire's stage latencies → `filter::StageTimes`.

#include <cstdint>

#include "toch/filter/field_dataset.h"
#include "toch/filter/refiner.h"
#include "toch/transports/messages.h"

namespace toch::service {

filter::StreamFrame ToStreamFrame(const transports::FrameMsg& m);

/// Precondition: the frame gives the hand as parameters (not as an observation).
filter::TrackedFrame ToTrackedFrame(const transports::FrameMsg& m);

/// What the service adds to the refiner's own times, nanoseconds.
struct WireTimes {
  /// Decoding and validating the frame.
  std::int64_t decode_ns = 0;
  /// From the end of its decoding to the moment its worker took it.
  std::int64_t queue_ns = 0;
};

/// The refiner's answer on the wire. Its `total` runs from the frame's receipt off the socket to
/// the refiner's return: `decode + queue` and the refiner's own total.
transports::RefinedMsg ToRefinedMsg(const filter::RefinedFrame& f, const WireTimes& wire = {});

/// The tracker's frame echoed as `kPassthrough` with `reason`, its keypoints or vertices as it
/// sent them: a frame the service answers without a refiner (the stream limit reached, the One
/// Euro method). Its `total` is `total_ns`.
transports::RefinedMsg EchoedMsg(const filter::StreamFrame& f, std::string_view reason,
                                 const WireTimes& wire, std::int64_t total_ns);

/// The stages `filter::StageLatencies` summarises (the wire's decode time is part of its total).
filter::StageTimes ToStageTimes(const transports::StageLatenciesNs& l);

}  // namespace toch::service
