// The `.tochcap` capture format, the player's schedule and the live recorder over a real
// loopback socket.

#include "toch/replay/capture.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <thread>

#include "toch/replay/player.h"
#include "toch/replay/recorder.h"
#include "toch/transports/codec.h"
#include "toch/transports/zmq_endpoints.h"

namespace toch::replay {
namespace {

namespace fs = std::filesystem;

constexpr int kNumFrames = 6;
constexpr std::int64_t kFrameNs = 33'333'333;
/// How long the live test publishes before it gives up on the recorder, seconds.
constexpr double kLiveDeadlineS = 20.0;

std::vector<CapturedMessage> SomeMessages() {
  return {{"frame", 100, std::string("\x81\xa1v\x01", 4)},
          {"refined", 250, "payload with a \0 byte"},
          {"stats", -7, ""},
          {"object", 1'700'000'000'000'000'000, std::string(3000, 'x')}};
}

fs::path TempPath(const std::string& name) {
  return fs::temp_directory_path() /
         (name + "-" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) +
          kCaptureExtension);
}

TEST(CaptureTest, RoundTripsThroughAFileFlushedRecordByRecord) {
  const fs::path path = TempPath("capture-roundtrip");
  {
    CaptureWriter writer(path);
    for (const CapturedMessage& m : SomeMessages()) {
      writer.Append(m);
      // Flushed: a reader sees every appended record while the writer is still open.
      EXPECT_EQ(ReadCapture(path).messages.size(), static_cast<size_t>(writer.num_messages()));
    }
  }
  const Capture capture = ReadCapture(path);
  EXPECT_EQ(capture.messages, SomeMessages());
  EXPECT_FALSE(capture.truncated);
  fs::remove(path);
}

TEST(CaptureTest, AFileCutAtAnyByteKeepsEveryIntactRecord) {
  const std::vector<CapturedMessage> messages = SomeMessages();
  const std::string bytes = EncodeCapture(messages);
  // The byte offsets where records end.
  std::vector<size_t> ends;
  for (size_t n = 1; n <= messages.size(); ++n) {
    ends.push_back(EncodeCapture({messages.begin(), messages.begin() + n}).size());
  }
  for (size_t cut = 0; cut < bytes.size(); ++cut) {
    const std::string head = bytes.substr(0, cut);
    if (cut < 8) {
      EXPECT_THROW(DecodeCapture(head, "cut"), CaptureError) << cut;
      continue;
    }
    const Capture capture = DecodeCapture(head, "cut");
    const size_t intact =
        static_cast<size_t>(std::upper_bound(ends.begin(), ends.end(), cut) - ends.begin());
    ASSERT_EQ(capture.messages.size(), intact) << "cut at byte " << cut;
    for (size_t i = 0; i < intact; ++i) EXPECT_EQ(capture.messages[i], messages[i]);
    const bool at_boundary = cut == 8 || std::find(ends.begin(), ends.end(), cut) != ends.end();
    EXPECT_EQ(capture.truncated.has_value(), !at_boundary) << "cut at byte " << cut;
  }
}

TEST(CaptureTest, ACorruptRecordIsNamedWithItsOffset) {
  std::string bytes = EncodeCapture(SomeMessages());
  const size_t second = EncodeCapture({SomeMessages()[0]}).size();
  bytes[second + 12] ^= 0x40;  // inside the second record's payload
  try {
    DecodeCapture(bytes, "bad.tochcap");
    FAIL() << "a corrupt record was read";
  } catch (const CaptureError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.tochcap: record 1 at byte " + std::to_string(second) +
                                         ": CRC mismatch"),
              std::string::npos)
        << e.what();
  }
  EXPECT_THROW(DecodeCapture("TOCHREC\n", "x"), CaptureError);
}

std::vector<TimedMessage> Frames() {
  std::vector<TimedMessage> out;
  for (int i = 0; i < kNumFrames; ++i) {
    transports::FrameMsg frame;
    frame.stream = "s";
    frame.seq = 10 + static_cast<std::uint64_t>(i);
    frame.t_ns = 5 + i * kFrameNs;
    frame.object.id = "box";
    out.push_back({std::string(transports::kFrameTopic), frame.t_ns, transports::Encode(frame)});
  }
  out.push_back({"object", out.back().t_ns, "mesh"});
  return out;
}

TEST(PlayerTest, LoopsRenumberTheFramesIntoOneContinuousStream) {
  const std::vector<TimedMessage> messages = Frames();
  std::vector<transports::FrameMsg> sent;
  std::vector<std::string> topics;
  PlayerOptions options;
  options.speed = 0.0;
  options.passes = 3;
  const std::atomic<bool> stop{false};
  const PlayStats stats = Play(
      messages, options,
      [&](const TimedMessage& m) {
        topics.push_back(m.topic);
        if (m.topic == transports::kFrameTopic) {
          sent.push_back(transports::DecodeFrame(m.payload).value());
        }
      },
      stop);
  EXPECT_EQ(stats.sent, 3 * static_cast<std::int64_t>(messages.size()));
  EXPECT_TRUE(stats.lateness_ns.empty());
  ASSERT_EQ(sent.size(), 3u * kNumFrames);
  for (size_t i = 0; i < sent.size(); ++i) {
    EXPECT_EQ(sent[i].seq, 10 + i) << i;
    EXPECT_EQ(sent[i].t_ns, 5 + static_cast<std::int64_t>(i) * kFrameNs) << i;
  }
  EXPECT_EQ(topics[kNumFrames], "object");
}

TEST(PlayScheduleTest, DueTimesAreTheRecordingsOffsetsOverTheSpeedFromOneStart) {
  const std::vector<TimedMessage> messages = Frames();
  for (const double speed : {1.0, 2.0, 0.5, 3.0}) {
    const PlaySchedule schedule(messages, speed);
    EXPECT_EQ(schedule.span_ns(), kNumFrames * kFrameNs) << speed;  // 5 gaps and one period
    for (std::int64_t pass = 0; pass < 3; ++pass) {
      for (size_t i = 0; i < messages.size(); ++i) {
        const std::int64_t offset =
            messages[i].t_ns - messages[0].t_ns + pass * kNumFrames * kFrameNs;
        // Each due time depends on the message alone, never on the ones before it.
        EXPECT_EQ(schedule.DueNs(i, pass),
                  static_cast<std::int64_t>(std::floor(static_cast<double>(offset) / speed)))
            << "speed " << speed << ", pass " << pass << ", message " << i;
      }
    }
  }
  // An hour of 30 Hz frames at speed 1: the last is due exactly at its offset (no drift).
  const PlaySchedule hour(messages, 1.0);
  const std::int64_t passes = 3600 * 30 / kNumFrames;
  EXPECT_EQ(hour.DueNs(kNumFrames - 1, passes),
            (kNumFrames - 1) * kFrameNs + passes * kNumFrames * kFrameNs);
  EXPECT_EQ(PlaySchedule(messages, 0.0).DueNs(3, 2), 0);  // as fast as possible
  EXPECT_THROW(PlaySchedule(messages, -1.0), std::invalid_argument);
  EXPECT_THROW(PlaySchedule(messages, std::nan("")), std::invalid_argument);
}

TEST(PlayScheduleTest, ALoopWrapsTheFramesOntoOneContinuousStream) {
  const std::vector<TimedMessage> messages = Frames();
  const PlaySchedule schedule(messages, 2.0);
  const std::int64_t span = schedule.span_ns();
  // The first frame of pass 1 follows the last of pass 0 by one frame period, seq by one.
  const transports::FrameMsg last =
      transports::DecodeFrame(schedule.MessageOf(kNumFrames - 1, 0).payload).value();
  const TimedMessage wrapped = schedule.MessageOf(0, 1);
  const transports::FrameMsg first = transports::DecodeFrame(wrapped.payload).value();
  EXPECT_EQ(first.seq, last.seq + 1);
  EXPECT_EQ(first.t_ns - last.t_ns, kFrameNs);
  EXPECT_EQ(wrapped.t_ns, messages[0].t_ns + span);
  EXPECT_NEAR(static_cast<double>(schedule.DueNs(0, 1) - schedule.DueNs(kNumFrames - 1, 0)),
              kFrameNs / 2.0, 1.0);  // rounded down to the nanosecond
  // Pass 0 is the recording as it is; a message that is not a frame keeps its payload.
  EXPECT_EQ(schedule.MessageOf(2, 0).payload, messages[2].payload);
  EXPECT_EQ(schedule.MessageOf(kNumFrames, 4).payload, "mesh");
  EXPECT_EQ(schedule.MessageOf(kNumFrames, 4).t_ns, messages[kNumFrames].t_ns + 4 * span);
}

TEST(PlayerTest, KeepsTheOrderAndNeverSendsEarly) {
  const std::vector<TimedMessage> messages = Frames();
  PlayerOptions options;
  options.speed = 8.0;  // 4 ms between frames
  const std::atomic<bool> stop{false};
  const auto start = std::chrono::steady_clock::now();
  std::vector<double> sent_ms;
  const PlayStats stats = Play(
      messages, options,
      [&](const TimedMessage&) {
        sent_ms.push_back(
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                .count());
      },
      stop);
  ASSERT_EQ(stats.sent, static_cast<std::int64_t>(messages.size()));
  ASSERT_EQ(stats.lateness_ns.size(), messages.size());
  for (size_t i = 0; i < messages.size(); ++i) {
    const double due_ms = 1e-6 * static_cast<double>(messages[i].t_ns - messages[0].t_ns) / 8.0;
    EXPECT_GE(sent_ms[i], due_ms) << i;
    EXPECT_GE(stats.lateness_ns[i], 0) << i;
  }
}

TEST(PlayerTest, StopsWhenAskedAndRejectsABadSpeedOrSpin) {
  const std::atomic<bool> stop{true};
  EXPECT_EQ(Play(
                Frames(), {}, [](const TimedMessage&) {}, stop)
                .sent,
            0);
  PlayerOptions bad;
  bad.speed = -1.0;
  EXPECT_THROW(Play(
                   Frames(), bad, [](const TimedMessage&) {}, stop),
               std::invalid_argument);
  PlayerOptions bad_spin;
  bad_spin.spin = std::chrono::microseconds(-1);
  EXPECT_THROW(Play(
                   Frames(), bad_spin, [](const TimedMessage&) {}, stop),
               std::invalid_argument);
}

/// Messages in the capture at `path` so far; 0 before the recorder has created it.
size_t ReadCaptureSize(const fs::path& path) {
  try {
    return ReadCapture(path).messages.size();
  } catch (const CaptureError&) {
    return 0;
  }
}

TEST(RecorderTest, CapturesTheChosenTopicsOfALivePublisherOverLoopback) {
  zmq::context_t context(1);
  transports::Publisher pub(context, "tcp://127.0.0.1:*");
  const fs::path path = TempPath("capture-live");
  RecorderOptions options;
  options.endpoint = pub.endpoint();
  options.topics = {"frame", "stats"};
  options.max_messages = 4;
  std::atomic<bool> stop{false};
  RecorderStats stats;
  std::thread recorder([&] { stats = RecordLive(options, path, stop); });
  // Publish until the recorder has joined and taken its messages (ZeroMQ's slow joiner drops
  // what is sent before). Only `frame` and `stats` are captured; `frames` and `refined` are not.
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::duration<double>(kLiveDeadlineS);
  std::int64_t n = 0;
  while (std::chrono::steady_clock::now() < deadline && ReadCaptureSize(path) < 4) {
    pub.Publish("frames", "not captured");
    pub.Publish("refined", "not captured");
    pub.Publish(n % 2 == 0 ? "frame" : "stats", std::to_string(n));
    ++n;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  stop = true;
  recorder.join();
  const Capture capture = ReadCapture(path);
  ASSERT_EQ(capture.messages.size(), 4u);
  EXPECT_EQ(stats.total, 4);
  for (size_t i = 0; i < capture.messages.size(); ++i) {
    const CapturedMessage& m = capture.messages[i];
    EXPECT_TRUE(m.topic == "frame" || m.topic == "stats") << m.topic;
    EXPECT_EQ(m.topic, std::stoll(m.payload) % 2 == 0 ? "frame" : "stats");
    if (i > 0) {
      EXPECT_EQ(std::stoll(m.payload), std::stoll(capture.messages[i - 1].payload) + 1);
      EXPECT_GE(m.recv_ns, capture.messages[i - 1].recv_ns);
    }
  }
  fs::remove(path);
}

/// The frames of a tracker's stream (`seq` 0, 1, ...) with an object message before them, as
/// wire payloads.
std::vector<std::pair<std::string, std::string>> WireMessages(int num_frames) {
  transports::ObjectMsg object;
  object.id = "box";
  object.mesh.vertices.resize(3, 3);
  object.mesh.vertices << 0, 0, 0, 0.1f, 0, 0, 0, 0.1f, 0;
  object.mesh.faces.resize(1, 3);
  object.mesh.faces << 0, 1, 2;
  std::vector<std::pair<std::string, std::string>> out = {
      {std::string(transports::kObjectTopic), transports::Encode(object)}};
  for (const TimedMessage& m : Frames()) {
    if (static_cast<int>(out.size()) > num_frames) break;
    if (m.topic == transports::kFrameTopic) out.emplace_back(m.topic, m.payload);
  }
  return out;
}

TEST(RecorderTest, ACaptureCutAtAnyByteReadsBackEveryRecordBeforeTheCut) {
  // A capture as `toch record` writes it: the live recorder on a loopback publisher.
  zmq::context_t context(1);
  transports::Publisher pub(context, "tcp://127.0.0.1:*");
  const fs::path path = TempPath("capture-cut");
  const std::vector<std::pair<std::string, std::string>> wire = WireMessages(3);
  RecorderOptions options;
  options.endpoint = pub.endpoint();
  options.max_messages = static_cast<std::int64_t>(wire.size());
  std::atomic<bool> stop{false};
  std::thread recorder([&] { RecordLive(options, path, stop); });
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::duration<double>(kLiveDeadlineS);
  for (std::size_t n = 0;
       std::chrono::steady_clock::now() < deadline && ReadCaptureSize(path) < wire.size(); ++n) {
    pub.Publish(wire[n % wire.size()].first, wire[n % wire.size()].second);
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  stop = true;
  recorder.join();
  const Capture whole = ReadCapture(path);
  ASSERT_EQ(whole.messages.size(), wire.size());
  ASSERT_FALSE(whole.truncated);

  std::string bytes;
  {
    std::ifstream in(path, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  // The writer's bytes are the documented framing: where each record ends follows from them.
  ASSERT_EQ(bytes, EncodeCapture(whole.messages));
  std::vector<size_t> ends;
  for (size_t n = 1; n <= whole.messages.size(); ++n) {
    ends.push_back(EncodeCapture({whole.messages.begin(), whole.messages.begin() + n}).size());
  }
  // Cut the file itself, from its end down to nothing, as a recorder killed mid-write leaves it.
  for (size_t cut = bytes.size(); cut-- > 0;) {
    fs::resize_file(path, cut);
    if (cut < 8) {
      EXPECT_THROW(ReadCapture(path), CaptureError) << "cut at byte " << cut;
      continue;
    }
    Capture capture;
    ASSERT_NO_THROW(capture = ReadCapture(path)) << "cut at byte " << cut;
    const size_t before =
        static_cast<size_t>(std::upper_bound(ends.begin(), ends.end(), cut) - ends.begin());
    ASSERT_EQ(capture.messages.size(), before) << "cut at byte " << cut;
    for (size_t i = 0; i < before; ++i) {
      ASSERT_EQ(capture.messages[i], whole.messages[i]) << "cut at byte " << cut;
    }
    const bool at_boundary = cut == 8 || std::find(ends.begin(), ends.end(), cut) != ends.end();
    ASSERT_EQ(capture.truncated.has_value(), !at_boundary) << "cut at byte " << cut;
    if (capture.truncated) {
      EXPECT_NE(capture.truncated->find("record " + std::to_string(before)), std::string::npos)
          << *capture.truncated;
    }
  }
  fs::remove(path);
}

}  // namespace
}  // namespace toch::replay
