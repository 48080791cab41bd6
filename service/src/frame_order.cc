#include "toch/service/frame_order.h"

namespace toch::service {

std::string_view FrameOrderReason(FrameOrder order) {
  switch (order) {
    case FrameOrder::kDuplicate:
      return "duplicate_seq";
    case FrameOrder::kBackwards:
      return "time_backwards";
    case FrameOrder::kNext:
    case FrameOrder::kRestart:
      return "";
  }
  return "";
}

FrameOrder StreamOrder::Check(std::uint64_t seq, std::int64_t t_ns) {
  FrameOrder order = FrameOrder::kNext;
  if (last_seq_) {
    if (seq == *last_seq_) {
      order = FrameOrder::kDuplicate;
    } else if (t_ns <= last_t_ns_) {
      // t_ns <= last_t_ns_, so the unsigned difference is exact, whatever the values.
      const std::uint64_t back =
          static_cast<std::uint64_t>(last_t_ns_) - static_cast<std::uint64_t>(t_ns);
      order = back > static_cast<std::uint64_t>(restart_ns_) ? FrameOrder::kRestart
                                                              : FrameOrder::kBackwards;
    }
  }
  if (Accepted(order)) {
    last_seq_ = seq;
    last_t_ns_ = t_ns;
  }
  return order;
}

}  // namespace toch::service
