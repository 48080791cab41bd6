#include "toch/eval/wire_load.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <map>
#include <string>
#include <thread>
#include <zmq.hpp>

#include "toch/transports/codec.h"

namespace toch::eval {
namespace {

std::vector<transports::FrameMsg> Sequence(int n) {
  std::vector<transports::FrameMsg> frames(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    frames[i].stream = "tracked";
    frames[i].hand.trans = {0.001 * i, 0.0, 0.0};
    frames[i].object.id = "mug";
  }
  return frames;
}

TEST(WireLoadTest, StreamsAreSpreadOverThePeriodAndCycleThroughTheSequence) {
  const Load load = MakeLoad(Sequence(5), {100.0, 4, 0.1});
  ASSERT_EQ(load.planned.size(), 40u);
  ASSERT_EQ(load.messages.size(), 40u);
  for (std::size_t i = 1; i < load.planned.size(); ++i) {
    EXPECT_GE(load.planned[i].due_ns, load.planned[i - 1].due_ns);
  }
  // 100 Hz over 4 streams: a frame every 2.5 ms, the streams in turn.
  EXPECT_EQ(load.planned[0].stream, "bench/0");
  EXPECT_EQ(load.planned[1].stream, "bench/1");
  EXPECT_EQ(load.planned[1].due_ns, 2'500'000);
  EXPECT_EQ(load.planned[4].seq, 1u);
  EXPECT_EQ(load.planned[4].due_ns, 10'000'000);
  const auto decoded = transports::DecodeFrame(load.messages[5].payload);
  ASSERT_TRUE(decoded) << decoded.error().message;
  EXPECT_EQ(decoded.value().stream, "bench/1");
  EXPECT_EQ(decoded.value().t_ns, load.messages[5].recv_ns);
  // Stream 1 starts a quarter into the sequence: its frame 1 is the sequence's frame 2.
  EXPECT_DOUBLE_EQ(decoded.value().hand.trans[0], 0.002);
  EXPECT_THROW(MakeLoad({}, {}), std::invalid_argument);
  EXPECT_THROW(MakeLoad(Sequence(1), {30.0, 0, 1.0}), std::invalid_argument);
}

TEST(WireLoadTest, LatencyRunsFromTheIntendedSendTimeAndUnansweredFramesAreDrops) {
  const std::vector<PlannedFrame> planned = {
      {"a", 0, 0}, {"a", 1, 10'000'000}, {"a", 2, 20'000'000}, {"a", 3, 30'000'000}};
  const std::int64_t start = 1'000'000'000;
  // Frame 1 was sent late and answered 7 ms after its due time; frame 2 twice; frame 3 never.
  transports::StageLatenciesNs service;
  service.field_ns = 500'000;
  service.total_ns = 2'000'000;
  const std::vector<Receipt> receipts = {
      {"a", 0, service, start + 3'000'000, "passthrough (warmup)"},
      {"a", 1, service, start + 17'000'000, "degraded (budget_exhausted)"},
      {"a", 2, service, start + 24'000'000, "refined"},
      {"a", 2, service, start + 90'000'000, "degraded (diverged)"},
      {"b", 0, service, start, "degraded (diverged)"}};
  const LoadResult r = Measure(planned, start, receipts, 0.04);
  EXPECT_EQ(r.sent, 4);
  EXPECT_EQ(r.answered, 3);
  EXPECT_EQ(r.drops, 1);
  EXPECT_EQ(r.latencies_ms, (std::vector<double>{3.0, 7.0, 4.0}));
  EXPECT_DOUBLE_EQ(r.p50_ms, 4.0);
  EXPECT_DOUBLE_EQ(r.max_ms, 7.0);
  EXPECT_DOUBLE_EQ(r.service_ms.at("total").first, 2.0);
  EXPECT_DOUBLE_EQ(r.service_ms.at("field").second, 0.5);
  EXPECT_EQ(r.service_ms.count("fit"), 0u);  // it never ran
  EXPECT_DOUBLE_EQ(r.throughput_fps, 75.0);
  // Each answered frame's first answer counts, once.
  EXPECT_EQ(r.statuses,
            (std::map<std::string, std::int64_t>{
                {"passthrough (warmup)", 1}, {"degraded (budget_exhausted)", 1}, {"refined", 1}}));
  EXPECT_EQ(r.degraded(), 1);
  EXPECT_FALSE(r.Sustained());  // a drop
}

TEST(WireLoadTest, AQueueThatGrowsThroughTheRunIsNotSustained) {
  LoadResult steady, growing;
  for (int i = 0; i < 400; ++i) {
    steady.latencies_ms.push_back(5.0 + (i % 7));
    growing.latencies_ms.push_back(5.0 + 0.5 * i);
  }
  EXPECT_TRUE(steady.Sustained());
  EXPECT_FALSE(growing.Sustained());
}

TEST(WireLoadTest, TheCollectorReceivesRefinedFramesOverLoopback) {
  zmq::context_t context(1);
  zmq::socket_t pub(context, zmq::socket_type::pub);
  pub.set(zmq::sockopt::linger, 0);
  pub.bind("tcp://127.0.0.1:*");
  ReceiptCollector collector(pub.get(zmq::sockopt::last_endpoint));
  transports::ReadyMsg ready;
  ready.workers = 1;
  ready.queue_policy = "all";
  transports::RefinedMsg refined;
  refined.stream = "s";
  refined.seq = 7;
  refined.latency.total_ns = 1234;
  refined.status = transports::RefineStatus::kDegraded;
  refined.reason = "budget_exhausted";
  // Until the subscription has reached the publisher, messages are lost: send ready until seen.
  for (int i = 0; i < 200 && !collector.ready(); ++i) {
    pub.send(zmq::buffer(std::string("ready")), zmq::send_flags::sndmore);
    pub.send(zmq::buffer(transports::Encode(ready)), zmq::send_flags::none);
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(collector.ready());
  const std::int64_t before = SteadyNowNs();
  pub.send(zmq::buffer(std::string("refined")), zmq::send_flags::sndmore);
  pub.send(zmq::buffer(transports::Encode(refined)), zmq::send_flags::none);
  for (int i = 0; i < 200 && collector.count() == 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  const std::vector<Receipt> receipts = collector.Stop();
  ASSERT_EQ(receipts.size(), 1u);
  EXPECT_EQ(receipts[0].stream, "s");
  EXPECT_EQ(receipts[0].seq, 7u);
  EXPECT_EQ(receipts[0].latency.total_ns, 1234);
  EXPECT_EQ(receipts[0].status, "degraded (budget_exhausted)");
  EXPECT_GE(receipts[0].steady_ns, before);
}

}  // namespace
}  // namespace toch::eval
