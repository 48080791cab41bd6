#include "toch/service/stream_queue.h"

namespace toch::service {

std::string_view QueuePolicyName(QueuePolicy policy) {
  return policy == QueuePolicy::kAll ? "all" : "latest";
}

}  // namespace toch::service
