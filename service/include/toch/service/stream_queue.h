#pragma once

/// The frames of one stream waiting for its worker, under an explicit policy.
///
/// - `kLatest` (the live default) holds one frame: a new frame replaces the one waiting, which
///   is dropped and counted. A live tracker wants the newest hand answered, never a backlog.
/// - `kAll` (replay, benchmarks) holds up to `capacity` frames and hands out every one in
///   order; a frame that finds the queue full is dropped and counted.
///
/// Not synchronised: its owner (a worker) guards it.

#include <cstddef>
#include <deque>
#include <optional>
#include <string_view>
#include <utility>

namespace toch::service {

enum class QueuePolicy { kLatest, kAll };

/// "latest" or "all".
std::string_view QueuePolicyName(QueuePolicy policy);
/// The policy `QueuePolicyName` names `name`, or none.
std::optional<QueuePolicy> ParseQueuePolicy(std::string_view name);

/// What `StreamQueue::Push` did.
enum class Enqueued {
  kQueued,
  /// Queued; the frame that was waiting was dropped (`kLatest`).
  kSuperseded,
  /// Not queued: full (`kAll`).
  kFull,
};

template <typename T>
class StreamQueue {
 public:
  /// Precondition: `capacity >= 1` (only `kAll` reads it).
  StreamQueue(QueuePolicy policy, std::size_t capacity) : policy_(policy), capacity_(capacity) {}

  Enqueued Push(T item) {
    if (policy_ == QueuePolicy::kLatest && !items_.empty()) {
      items_.back() = std::move(item);
      return Enqueued::kSuperseded;
    }
    if (policy_ == QueuePolicy::kAll && items_.size() >= capacity_) return Enqueued::kFull;
    items_.push_back(std::move(item));
    return Enqueued::kQueued;
  }

  /// Precondition: not empty.
  T Pop() {
    T item = std::move(items_.front());
    items_.pop_front();
    return item;
  }

  bool empty() const { return items_.empty(); }
  std::size_t size() const { return items_.size(); }

 private:
  QueuePolicy policy_;
  std::size_t capacity_;
  std::deque<T> items_;
};

}  // namespace toch::service
