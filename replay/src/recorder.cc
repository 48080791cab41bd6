#include "toch/replay/recorder.h"

#include <chrono>
#include <cmath>
#include <stdexcept>
#include <zmq.hpp>

#include "toch/replay/capture.h"
#include "toch/transports/zmq_endpoints.h"

namespace toch::replay {

RecorderStats RecordLive(const RecorderOptions& options, const std::filesystem::path& out,
                         const std::atomic<bool>& stop) {
  if (options.topics.empty()) throw std::invalid_argument("the recorder needs at least one topic");
  if (!(std::isfinite(options.duration_s) && options.duration_s >= 0.0) ||
      options.max_messages < 0) {
    throw std::invalid_argument("the recorder's duration and message limit must be >= 0");
  }
  zmq::context_t context(1);
  transports::Subscriber::Options sub_options;
  sub_options.attach = options.bind ? transports::Attach::kBind : transports::Attach::kConnect;
  transports::Subscriber sub(context, options.endpoint, options.topics, sub_options);
  CaptureWriter writer(out);
  RecorderStats stats;
  const auto start = std::chrono::steady_clock::now();
  while (!stop && (options.max_messages == 0 || stats.total < options.max_messages)) {
    if (options.duration_s > 0.0 &&
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() >=
            options.duration_s) {
      break;
    }
    std::optional<transports::Received> message = sub.Receive(std::chrono::milliseconds(50));
    if (!message) continue;
    CapturedMessage captured;
    captured.recv_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                           std::chrono::system_clock::now().time_since_epoch())
                           .count();
    captured.topic = std::move(message->topic);
    captured.payload = std::move(message->payload);
    writer.Append(captured);
    ++stats.per_topic[captured.topic];
    ++stats.total;
  }
  return stats;
}

}  // namespace toch::replay
