#include "toch/replay/player.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <stdexcept>
#include <thread>

#include "toch/replay/capture.h"
#include "toch/replay/recording.h"
#include "toch/transports/codec.h"

namespace toch::replay {
namespace {

using Clock = std::chrono::steady_clock;

/// The longest a stop request waits while the player sleeps toward a due time.
constexpr std::chrono::milliseconds kStopPoll(50);
/// How long before a due time the player stops sleeping and spins.
constexpr std::chrono::microseconds kSpin(2000);

bool StartsWith(const std::filesystem::path& path, const char* magic, std::size_t size) {
  std::ifstream in(path, std::ios::binary);
  std::string head(size, '\0');
  return in.read(head.data(), static_cast<std::streamsize>(size)) &&
         head.compare(0, size, magic, size) == 0;
}

/// The recording's length plus one frame period (the median spacing), nanoseconds.
std::int64_t PassSpan(const std::vector<TimedMessage>& messages) {
  if (messages.size() < 2) return 1;
  std::vector<std::int64_t> gaps;
  for (std::size_t i = 1; i < messages.size(); ++i) {
    gaps.push_back(messages[i].t_ns - messages[i - 1].t_ns);
  }
  std::nth_element(gaps.begin(), gaps.begin() + gaps.size() / 2, gaps.end());
  return messages.back().t_ns - messages.front().t_ns +
         std::max<std::int64_t>(1, gaps[gaps.size() / 2]);
}

/// The payload of `message` in pass `pass`: a `frame` with its `seq` and `t_ns` advanced.
std::string PassPayload(const TimedMessage& message, std::int64_t pass, std::uint64_t seq_range,
                        std::int64_t span) {
  if (pass == 0 || message.topic != transports::kFrameTopic) return message.payload;
  auto decoded = transports::DecodeFrame(message.payload);
  if (!decoded) return message.payload;  // played as recorded: the refiner counts it
  transports::FrameMsg frame = decoded.value();
  frame.seq += static_cast<std::uint64_t>(pass) * seq_range;
  frame.t_ns += pass * span;
  return transports::Encode(frame);
}

}  // namespace

std::vector<TimedMessage> LoadPlayable(const std::filesystem::path& path,
                                       const std::vector<std::string>& topics) {
  std::vector<TimedMessage> out;
  if (StartsWith(path, "TOCHCAP\n", 8)) {
    for (CapturedMessage& m : ReadCapture(path).messages) {
      if (topics.empty() || std::find(topics.begin(), topics.end(), m.topic) != topics.end()) {
        out.push_back({std::move(m.topic), m.recv_ns, std::move(m.payload)});
      }
    }
  } else {
    for (const transports::FrameMsg& frame : ReadRecording(path).noisy) {
      out.push_back({std::string(transports::kFrameTopic), frame.t_ns, transports::Encode(frame)});
    }
  }
  std::stable_sort(out.begin(), out.end(),
                   [](const TimedMessage& a, const TimedMessage& b) { return a.t_ns < b.t_ns; });
  return out;
}

PlayStats Play(const std::vector<TimedMessage>& messages, const PlayerOptions& options,
               const std::function<void(const TimedMessage&)>& send,
               const std::atomic<bool>& stop) {
  if (!(std::isfinite(options.speed) && options.speed >= 0.0)) {
    throw std::invalid_argument(
        "the replay speed must be >= 0 and finite (0: as fast as possible)");
  }
  if (options.passes < 0) throw std::invalid_argument("the number of passes must be >= 0");
  PlayStats stats;
  if (messages.empty()) return stats;
  const std::int64_t span = PassSpan(messages);
  std::uint64_t min_seq = UINT64_MAX, max_seq = 0;
  for (const TimedMessage& m : messages) {
    if (m.topic != transports::kFrameTopic) continue;
    if (auto frame = transports::DecodeFrame(m.payload)) {
      min_seq = std::min(min_seq, frame.value().seq);
      max_seq = std::max(max_seq, frame.value().seq);
    }
  }
  const std::uint64_t seq_range = min_seq <= max_seq ? max_seq - min_seq + 1 : 0;
  const Clock::time_point start = Clock::now();
  const std::int64_t t0 = messages.front().t_ns;
  for (std::int64_t pass = 0; options.passes == 0 || pass < options.passes; ++pass) {
    for (const TimedMessage& m : messages) {
      if (stop) return stats;
      TimedMessage out{m.topic, m.t_ns + pass * span, PassPayload(m, pass, seq_range, span)};
      if (options.speed > 0.0) {
        const auto due = start + std::chrono::nanoseconds(static_cast<std::int64_t>(
                                     static_cast<double>(out.t_ns - t0) / options.speed));
        // Sleep to just before the due time, then spin: a sleeping thread wakes up to a few
        // milliseconds late on a loaded host, a spinning one within microseconds.
        while (!stop && Clock::now() < due - kSpin) {
          std::this_thread::sleep_until(std::min(due - kSpin, Clock::now() + kStopPoll));
        }
        while (!stop && Clock::now() < due) std::this_thread::yield();
        if (stop) return stats;
        stats.lateness_ns.push_back(
            std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - due).count());
      }
      send(out);
      ++stats.sent;
    }
  }
  return stats;
}

}  // namespace toch::replay
