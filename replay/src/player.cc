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

/// The number of `seq` values the frames span (max − min + 1), 0 without a decodable frame.
std::uint64_t SeqRange(const std::vector<TimedMessage>& messages) {
  std::uint64_t min_seq = UINT64_MAX, max_seq = 0;
  for (const TimedMessage& m : messages) {
    if (m.topic != transports::kFrameTopic) continue;
    if (auto frame = transports::DecodeFrame(m.payload)) {
      min_seq = std::min(min_seq, frame.value().seq);
      max_seq = std::max(max_seq, frame.value().seq);
    }
  }
  return min_seq <= max_seq ? max_seq - min_seq + 1 : 0;
}

void CheckSpeed(double speed) {
  if (!(std::isfinite(speed) && speed >= 0.0)) {
    throw std::invalid_argument(
        "the replay speed must be >= 0 and finite (0: as fast as possible)");
  }
}

}  // namespace

Playable LoadPlayable(const std::filesystem::path& path, const std::vector<std::string>& topics) {
  Playable out;
  if (StartsWith(path, "TOCHCAP\n", 8)) {
    Capture capture = ReadCapture(path);
    out.truncated = std::move(capture.truncated);
    for (CapturedMessage& m : capture.messages) {
      if (topics.empty() || std::find(topics.begin(), topics.end(), m.topic) != topics.end()) {
        out.messages.push_back({std::move(m.topic), m.recv_ns, std::move(m.payload)});
      }
    }
  } else {
    CutRecording cut = ReadRecordingUpToCut(path);
    out.truncated = std::move(cut.truncated);
    for (const transports::FrameMsg& frame : cut.recording.noisy) {
      out.messages.push_back(
          {std::string(transports::kFrameTopic), frame.t_ns, transports::Encode(frame)});
    }
  }
  std::stable_sort(out.messages.begin(), out.messages.end(),
                   [](const TimedMessage& a, const TimedMessage& b) { return a.t_ns < b.t_ns; });
  return out;
}

PlaySchedule::PlaySchedule(const std::vector<TimedMessage>& messages, double speed)
    : messages_(messages), speed_(speed) {
  CheckSpeed(speed);
  span_ns_ = PassSpan(messages);
  seq_range_ = SeqRange(messages);
}

TimedMessage PlaySchedule::MessageOf(std::size_t index, std::int64_t pass) const {
  const TimedMessage& m = messages_.at(index);
  TimedMessage out{m.topic, m.t_ns + pass * span_ns_, m.payload};
  if (pass == 0 || m.topic != transports::kFrameTopic) return out;
  auto decoded = transports::DecodeFrame(m.payload);
  if (!decoded) return out;  // played as recorded: the refiner counts it
  transports::FrameMsg frame = std::move(decoded).value();
  frame.seq += static_cast<std::uint64_t>(pass) * seq_range_;
  frame.t_ns += pass * span_ns_;
  out.payload = transports::Encode(frame);
  return out;
}

std::int64_t PlaySchedule::DueNs(std::size_t index, std::int64_t pass) const {
  if (speed_ == 0.0) return 0;
  const std::int64_t elapsed = messages_.at(index).t_ns + pass * span_ns_ - messages_.front().t_ns;
  return static_cast<std::int64_t>(std::floor(static_cast<double>(elapsed) / speed_));
}

PlayStats Play(const std::vector<TimedMessage>& messages, const PlayerOptions& options,
               const std::function<void(const TimedMessage&)>& send,
               const std::atomic<bool>& stop) {
  CheckSpeed(options.speed);
  if (options.passes < 0) throw std::invalid_argument("the number of passes must be >= 0");
  if (options.spin.count() < 0) throw std::invalid_argument("the player's spin must be >= 0");
  PlayStats stats;
  if (messages.empty()) return stats;
  const PlaySchedule schedule(messages, options.speed);
  const Clock::time_point start = Clock::now();
  stats.start_ns =
      std::chrono::duration_cast<std::chrono::nanoseconds>(start.time_since_epoch()).count();
  for (std::int64_t pass = 0; options.passes == 0 || pass < options.passes; ++pass) {
    for (std::size_t i = 0; i < messages.size(); ++i) {
      if (stop) return stats;
      const TimedMessage out = schedule.MessageOf(i, pass);
      if (options.speed > 0.0) {
        // Absolute: due times come from `start` alone, never from the previous send.
        const Clock::time_point due = start + std::chrono::nanoseconds(schedule.DueNs(i, pass));
        // Sleep to just before the due time, then busy-wait, without yielding the core (see
        // the file comment).
        while (!stop && Clock::now() < due - options.spin) {
          std::this_thread::sleep_until(std::min(due - options.spin, Clock::now() + kStopPoll));
        }
        while (!stop && Clock::now() < due) {
        }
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
