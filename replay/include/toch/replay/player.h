#pragma once

/// Plays recorded wire messages at their original timing: the player behind `toch replay`.
///
/// **What plays.** A `.tochrec` recording (recording.h) plays its `noisy` stream as `frame`
/// messages at their `t_ns`, the stream a tracker would have sent. A `.tochcap` capture
/// (capture.h) plays its messages of the chosen topics at their receive times.
///
/// **Timing.** Message `i` of a pass is due at `start + (t_i − t_0) / speed`, against the steady
/// clock, with `start` taken once: the schedule is absolute, so a late message delays no other
/// one and the error never accumulates. The player sleeps to 2 ms before a due time and spins the
/// rest (at 30 Hz, 6 % of a core), since a sleeping thread wakes up late on a loaded host. Speed 0
/// sends as fast as the transport takes them.
///
/// **Loops.** Pass `p` is due `p · span` after the first, where `span` is the recording's length
/// plus one frame period (the median spacing). A `frame` of pass `p` has its `seq` advanced by
/// `p · (seq range + 1)` and its `t_ns` by `p · span`, so the refiner sees one continuous stream
/// rather than time going backwards.

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace toch::replay {

/// A message due at a time.
struct TimedMessage {
  std::string topic;
  /// Its time in the recording, nanoseconds (any origin).
  std::int64_t t_ns = 0;
  std::string payload;
};

/// The messages of a recording or a capture, told apart by the file's magic; of a capture only
/// those whose topic is in `topics` (all when empty). Throws `RecordingError` or `CaptureError`
/// for a file that cannot be read, naming the cause.
std::vector<TimedMessage> LoadPlayable(const std::filesystem::path& path,
                                       const std::vector<std::string>& topics);

struct PlayerOptions {
  /// The playback rate against the original; 0 plays as fast as possible.
  double speed = 1.0;
  /// Passes over the messages; 0 loops until stopped.
  int passes = 1;
};

struct PlayStats {
  std::int64_t sent = 0;
  /// How late each message was handed to `send`, against its due time, nanoseconds (empty at
  /// speed 0).
  std::vector<std::int64_t> lateness_ns;
};

/// Plays `messages` (in order of `t_ns`) through `send`. Returns early, between two messages,
/// once `stop` is set. Throws `std::invalid_argument` for a negative or non-finite speed, or
/// negative passes.
PlayStats Play(const std::vector<TimedMessage>& messages, const PlayerOptions& options,
               const std::function<void(const TimedMessage&)>& send, const std::atomic<bool>& stop);

}  // namespace toch::replay
