#include "toch/service/stream_queue.h"

namespace toch::service {

std::string_view QueuePolicyName(QueuePolicy policy) {
  return policy == QueuePolicy::kAll ? "all" : "latest";
}

std::optional<QueuePolicy> ParseQueuePolicy(std::string_view name) {
  for (const QueuePolicy policy : {QueuePolicy::kLatest, QueuePolicy::kAll}) {
    if (name == QueuePolicyName(policy)) return policy;
  }
  return std::nullopt;
}

}  // namespace toch::service
