#pragma once

/// The order check of one stream's frames, before they reach its refiner.
///
/// A tracker's frames come with a sequence number and a capture time (nanoseconds on the
/// tracker's clock). A repeated frame (the same `seq` again) and a frame whose time does not
/// move forward would each reset the stream's window; they are rejected instead and counted,
/// so that one stray frame does not cost the stream its state. A large step back in time
/// (more than `restart_ns`) is a tracker that restarted with a new clock: accepted, and the
/// refiner starts a new window as for any time going backwards.

#include <cstdint>
#include <optional>
#include <string_view>

namespace toch::service {

enum class FrameOrder {
  /// In order: after the previous frame in time with another `seq`.
  kNext,
  /// The previous frame's `seq` again.
  kDuplicate,
  /// At or before the previous frame's time, within `restart_ns`.
  kBackwards,
  /// More than `restart_ns` before the previous frame: the tracker restarted.
  kRestart,
};

/// "duplicate_seq" and "time_backwards" for the rejected kinds; empty for the accepted ones.
std::string_view FrameOrderReason(FrameOrder order);

/// Whether `order` lets the frame through to the refiner.
inline bool Accepted(FrameOrder order) {
  return order == FrameOrder::kNext || order == FrameOrder::kRestart;
}

class StreamOrder {
 public:
  /// Precondition: `restart_ns > 0`.
  explicit StreamOrder(std::int64_t restart_ns = 1'000'000'000) : restart_ns_(restart_ns) {}

  /// Classifies the next frame and, when accepted, remembers it as the previous one.
  FrameOrder Check(std::uint64_t seq, std::int64_t t_ns);

 private:
  std::int64_t restart_ns_;
  std::optional<std::uint64_t> last_seq_;
  std::int64_t last_t_ns_ = 0;
};

}  // namespace toch::service
