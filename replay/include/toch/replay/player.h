#pragma once

/// Plays recorded wire messages at their original timing: the player behind `toch replay`.
///
/// **What plays.** A `.tochrec` recording (recording.h) plays its `noisy` stream as `frame`
/// messages at their `t_ns`, the stream a tracker would have sent. A `.tochcap` capture
/// (capture.h) plays its messages of the chosen topics at their receive times.
///
/// **Timing.** Message `i` of a pass is due at `start + (t_i − t_0) / speed`, against the steady
/// clock, with `start` taken once: the schedule is absolute, so a late message delays no other
/// one and the error never accumulates. The player sleeps to `PlayerOptions::spin` (200 µs) before
/// a due time and busy-waits the rest (at 30 Hz, 0.6 % of a core), since a sleeping thread wakes
/// up late on a loaded host. It does not yield while it waits: a yielding thread hands its core
/// to whatever else is runnable (a build) and gets it back a scheduler tick later, milliseconds
/// late. A thread of normal priority can still wait for a core on a host whose cores are all
/// busy; `toch replay --realtime` runs the player under `SCHED_FIFO`, where it wakes on time
/// without spinning. Speed 0 sends as fast as the transport takes them.
///
/// **Loops.** Pass `p` is due `p · span` after the first, where `span` is the recording's length
/// plus one frame period (the median spacing). A `frame` of pass `p` has its `seq` advanced by
/// `p · (seq range + 1)` and its `t_ns` by `p · span`, so the refiner sees one continuous stream
/// rather than time going backwards.

#include <atomic>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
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

/// What a file gives to play.
struct Playable {
  /// In order of `t_ns`.
  std::vector<TimedMessage> messages;
  /// Set when the file was cut off mid-write (its writer killed): where. Every message wholly
  /// before the cut is in `messages`.
  std::optional<std::string> truncated;
};

/// The messages of a recording or a capture, told apart by the file's magic; of a capture only
/// those whose topic is in `topics` (all when empty). A file cut off mid-write plays up to the
/// cut (`ReadCapture`, `ReadRecordingUpToCut`). Throws `RecordingError` or `CaptureError` for a
/// file that cannot be read, naming the cause.
Playable LoadPlayable(const std::filesystem::path& path, const std::vector<std::string>& topics);

/// When each message of each pass is due, and what it carries then: the timing and loop rules
/// above as arithmetic, with no clock, so that they can be checked exactly.
class PlaySchedule {
 public:
  /// `messages` in order of `t_ns`, kept by reference (they must outlive the schedule), and the
  /// playback rate (0 is "as fast as possible", for which `DueNs` is 0). Throws
  /// `std::invalid_argument` for a negative or non-finite speed.
  PlaySchedule(const std::vector<TimedMessage>& messages, double speed);

  /// A pass's length in recording time: the recording's length plus one frame period (the
  /// median spacing), nanoseconds; 1 for fewer than two messages.
  std::int64_t span_ns() const { return span_ns_; }

  /// Message `index` as pass `pass` sends it: `t_ns` advanced by `pass · span_ns()`; a `frame`'s
  /// payload with its `seq` advanced by `pass · (seq range + 1)` and its `t_ns` as the message's.
  TimedMessage MessageOf(std::size_t index, std::int64_t pass) const;

  /// When message `index` of pass `pass` is due, nanoseconds after the start of play:
  /// `(t_i + pass · span − t_0) / speed`, rounded down.
  std::int64_t DueNs(std::size_t index, std::int64_t pass) const;

 private:
  const std::vector<TimedMessage>& messages_;
  double speed_;
  std::int64_t span_ns_ = 1;
  std::uint64_t seq_range_ = 0;
};

struct PlayerOptions {
  /// The playback rate against the original; 0 plays as fast as possible.
  double speed = 1.0;
  /// Passes over the messages; 0 loops until stopped.
  int passes = 1;
  /// How long before each due time the player stops sleeping and busy-waits; 0 only sleeps (for
  /// a real-time thread, which wakes on time). Not negative.
  std::chrono::nanoseconds spin = std::chrono::microseconds(200);
};

struct PlayStats {
  std::int64_t sent = 0;
  /// When play started, the origin of every due time: nanoseconds on the steady clock
  /// (`CLOCK_MONOTONIC`, shared by every process of the host), 0 when nothing played. A receiver
  /// on the same host times each message from its due time `start_ns + DueNs(i, pass)`.
  std::int64_t start_ns = 0;
  /// How late each message was handed to `send`, against its due time on the steady clock,
  /// nanoseconds, in the order sent (empty at speed 0). Never negative: no message goes early.
  std::vector<std::int64_t> lateness_ns;
};

/// Plays `messages` (in order of `t_ns`) through `send`. Returns early, between two messages,
/// once `stop` is set. Throws `std::invalid_argument` for a negative or non-finite speed,
/// negative passes or a negative spin.
PlayStats Play(const std::vector<TimedMessage>& messages, const PlayerOptions& options,
               const std::function<void(const TimedMessage&)>& send, const std::atomic<bool>& stop);

}  // namespace toch::replay
