#pragma once

/// Captures a live ZeroMQ stream into a `.tochcap` file (capture.h): the recorder behind
/// `toch record`. It subscribes to the chosen topics (matched exactly, as the wire's subscribers
/// do), stamps each message with its time of receipt on the system clock, and appends it, flushed.
/// A connecting recorder survives its publisher restarting: ZeroMQ reconnects by itself, and the
/// capture goes on.

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

namespace toch::replay {

struct RecorderOptions {
  /// The publisher's endpoint (`tcp://127.0.0.1:5556`).
  std::string endpoint;
  /// Topics to capture; each is matched exactly.
  std::vector<std::string> topics = {"frame", "refined", "stats", "object"};
  /// Bind the endpoint instead of connecting to it.
  bool bind = false;
  /// Stop after this long, seconds (0: until stopped).
  double duration_s = 0.0;
  /// Stop after this many messages (0: until stopped).
  std::int64_t max_messages = 0;
};

struct RecorderStats {
  /// Messages captured, per topic.
  std::map<std::string, std::int64_t> per_topic;
  std::int64_t total = 0;
};

/// Records until `stop` is set or a limit of `options` is reached. Throws
/// `transports::TransportError` when the endpoint cannot be opened, `CaptureError` when the file
/// cannot be written, and `std::invalid_argument` for no topics or a negative limit.
RecorderStats RecordLive(const RecorderOptions& options, const std::filesystem::path& out,
                         const std::atomic<bool>& stop);

}  // namespace toch::replay
