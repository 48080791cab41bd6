#include "toch/service/refine_service.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <functional>
#include <limits>
#include <map>
#include <set>
#include <thread>
#include <zmq.hpp>

#include "tiny_model.h"
#include "toch/core/primitives.h"
#include "toch/service/frame_order.h"
#include "toch/service/latency_window.h"
#include "toch/service/stream_queue.h"
#include "toch/service/stream_shard.h"
#include "toch/service/wire.h"
#include "toch/transports/codec.h"

namespace toch::service {
namespace {

namespace tp = transports;
using namespace std::chrono_literals;

constexpr std::int64_t kFrameNs = 33'333'333;  // 30 Hz
constexpr int kNumPoints = 500;
constexpr std::uint64_t kSeed = 9;

TEST(StreamShardTest, HashesIdsWithFnv1aAndSplitsThemIntoDisjointShards) {
  EXPECT_EQ(StreamHash(""), 0xcbf29ce484222325ull);
  EXPECT_EQ(StreamHash("a"), 0xaf63dc4c8601ec8cull);
  const StreamShard shards[] = {{0, 3}, {1, 3}, {2, 3}};
  std::map<int, int> owned;
  for (int i = 0; i < 300; ++i) {
    const std::string id = "stream-" + std::to_string(i);
    int owners = 0;
    for (int k = 0; k < 3; ++k) {
      if (shards[k].Owns(id)) {
        ++owners;
        ++owned[k];
      }
    }
    EXPECT_EQ(owners, 1) << id;
  }
  for (int k = 0; k < 3; ++k) EXPECT_GT(owned[k], 60) << "shard " << k;
  EXPECT_TRUE(StreamShard{}.Owns("anything"));
  EXPECT_FALSE((StreamShard{0, 0}).Validate().ok());
  EXPECT_FALSE((StreamShard{2, 2}).Validate().ok());
  EXPECT_TRUE((StreamShard{1, 2}).Validate().ok());
}

TEST(FrameOrderTest, RejectsRepeatsAndSmallStepsBackAndAcceptsARestartedClock) {
  StreamOrder order(1'000'000'000);
  EXPECT_EQ(order.Check(0, 1'000'000'000'000), FrameOrder::kNext);
  EXPECT_EQ(order.Check(1, 1'000'033'000'000), FrameOrder::kNext);
  EXPECT_EQ(order.Check(1, 1'000'066'000'000), FrameOrder::kDuplicate);
  EXPECT_EQ(order.Check(2, 1'000'033'000'000), FrameOrder::kBackwards);  // the same time
  EXPECT_EQ(order.Check(2, 1'000'000'000'000), FrameOrder::kBackwards);
  EXPECT_EQ(order.Check(2, 1'000'066'000'000), FrameOrder::kNext);  // the rejected left no trace
  EXPECT_EQ(order.Check(0, 5'000'000), FrameOrder::kRestart);  // a tracker restarted at 0
  EXPECT_EQ(order.Check(1, 38'000'000), FrameOrder::kNext);
  EXPECT_EQ(order.Check(2, std::numeric_limits<std::int64_t>::min()), FrameOrder::kRestart);
  EXPECT_EQ(FrameOrderReason(FrameOrder::kDuplicate), "duplicate_seq");
  EXPECT_EQ(FrameOrderReason(FrameOrder::kBackwards), "time_backwards");
  EXPECT_TRUE(FrameOrderReason(FrameOrder::kRestart).empty());
}

TEST(StreamQueueTest, LatestKeepsTheNewestAndAllKeepsEveryFrameUpToItsCapacity) {
  StreamQueue<int> latest(QueuePolicy::kLatest, 8);
  EXPECT_EQ(latest.Push(1), Enqueued::kQueued);
  EXPECT_EQ(latest.Push(2), Enqueued::kSuperseded);
  EXPECT_EQ(latest.Push(3), Enqueued::kSuperseded);
  ASSERT_EQ(latest.size(), 1u);
  EXPECT_EQ(latest.Pop(), 3);
  EXPECT_TRUE(latest.empty());

  StreamQueue<int> all(QueuePolicy::kAll, 3);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(all.Push(i), Enqueued::kQueued);
  EXPECT_EQ(all.Push(3), Enqueued::kFull);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(all.Pop(), i);
  EXPECT_EQ(QueuePolicyName(QueuePolicy::kAll), "all");
  EXPECT_EQ(QueuePolicyName(QueuePolicy::kLatest), "latest");
  EXPECT_EQ(ParseQueuePolicy("all"), QueuePolicy::kAll);
  EXPECT_EQ(ParseQueuePolicy("latest"), QueuePolicy::kLatest);
  EXPECT_EQ(ParseQueuePolicy("newest"), std::nullopt);
}

TEST(LatencyWindowTest, TakesNearestRankPercentilesPerStageAndStartsAfresh) {
  LatencyWindow window;
  for (int i = 1; i <= 101; ++i) {
    tp::StageLatenciesNs l;
    l.queue_ns = i;
    l.total_ns = 10 * i;
    window.Add(l);
  }
  const tp::StageLatencyPercentiles p = window.TakePercentiles();
  EXPECT_EQ(p.queue.p50_ns, 51);
  EXPECT_EQ(p.queue.p90_ns, 91);
  EXPECT_EQ(p.queue.p99_ns, 100);
  EXPECT_EQ(p.queue.max_ns, 101);
  EXPECT_EQ(p.total.max_ns, 1010);
  EXPECT_EQ(window.TakePercentiles().total.max_ns, 0);
}

TEST(WireTest, CarriesTheReasonAndTimesTheFrameFromItsReceipt) {
  filter::RefinedFrame f;
  f.stream = "s";
  f.status = filter::FrameStatus::kDegraded;
  f.fit_status = FitStatus::kBudgetExhausted;
  f.times.field_ns = 100;
  f.times.fit_ns = 300;
  f.times.observation_ns = 50;
  f.times.total_ns = 1000;
  const tp::RefinedMsg m = ToRefinedMsg(f, {20, 400});
  EXPECT_EQ(m.status, tp::RefineStatus::kDegraded);
  EXPECT_EQ(m.reason, "budget_exhausted");
  EXPECT_EQ(m.latency.queue_ns, 400);
  EXPECT_EQ(m.latency.fit_ns, 350);
  EXPECT_EQ(m.latency.total_ns, 1420);
  f.status = filter::FrameStatus::kPassthrough;
  f.passthrough_reason = filter::PassthroughReason::kUnknownObject;
  EXPECT_EQ(ToRefinedMsg(f).reason, "unknown_object");
  f.status = filter::FrameStatus::kRefined;
  EXPECT_TRUE(ToRefinedMsg(f).reason.empty());

  // Through the codec and back: revision 1.3's keys survive.
  const auto decoded = tp::DecodeRefined(tp::Encode(m));
  ASSERT_TRUE(decoded) << decoded.error().message;
  EXPECT_EQ(decoded.value().reason, "budget_exhausted");
  EXPECT_EQ(decoded.value().latency.queue_ns, 400);
}

/// A tracker and a consumer around one `RefineService` on loopback TCP: the tracker's frames go
/// out on an XPUB socket (so the test sees the service subscribe), the consumer reads `refined`,
/// `stats` and `ready`.
class ServiceHarness {
 public:
  struct Answers {
    std::map<std::string, std::vector<tp::RefinedMsg>> refined;  // by stream
    std::vector<tp::StatsMsg> stats;
    std::vector<tp::ReadyMsg> ready;
    std::size_t total() const {
      std::size_t n = 0;
      for (const auto& [stream, messages] : refined) n += messages.size();
      return n;
    }
  };

  explicit ServiceHarness(ServiceOptions options) : frames_(context_, zmq::socket_type::xpub) {
    objects_.Add("sphere", MakeSphere(0.04f, 24, 48), kNumPoints, kSeed);
    refiner_.streaming_weights = toch::testing::TinyWeights(
        ::testing::TempDir(), "service_test", filter::NetworkVariant::kStreaming, kSeed);
    refiner_.fitter.time_budget_s = 60.0;  // outputs must not depend on a loaded host's clock
    frames_.set(zmq::sockopt::linger, 0);
    frames_.bind("tcp://127.0.0.1:*");
    options.input = frames_.get(zmq::sockopt::last_endpoint);
    options.input_bind = false;
    options.output = "tcp://127.0.0.1:*";
    options.output_bind = true;
    options.stats_interval_s = 0.1;
    options.object_points = kNumPoints;
    options.object_seed = kSeed;
    service_ = std::make_unique<RefineService>(options, hands_, refiner_, device_, objects_);
    answers_socket_ = zmq::socket_t(context_, zmq::socket_type::sub);
    answers_socket_.set(zmq::sockopt::linger, 0);
    for (const char* topic : {"refined", "stats", "ready"}) {
      answers_socket_.set(zmq::sockopt::subscribe, topic);
    }
    answers_socket_.connect(service_->output_endpoint());
    runner_ = std::thread([this] { service_->Run(stop_); });
    WaitForSubscriber();
    if (!Collect([](const Answers& a) { return !a.ready.empty(); }, 10s)) {
      ADD_FAILURE() << "no ready message";
    }
  }

  ~ServiceHarness() {
    stop_ = true;
    if (runner_.joinable()) runner_.join();
  }

  void Send(std::string_view topic, const std::string& payload) {
    frames_.send(zmq::buffer(topic), zmq::send_flags::sndmore);
    frames_.send(zmq::buffer(payload), zmq::send_flags::none);
  }

  void SendFrame(const std::string& stream, std::uint64_t seq, std::int64_t t_ns,
                 const std::string& object = "sphere") {
    tp::FrameMsg m;
    m.stream = stream;
    m.seq = seq;
    m.t_ns = t_ns;
    m.hand.trans = {0.09, 0.055 + 0.0005 * static_cast<double>(seq % 20), 0.0};
    m.object.id = object;
    Send(tp::kFrameTopic, tp::Encode(m));
  }

  /// Reads answers until `done` holds or `timeout` passes; whether `done` held.
  bool Collect(const std::function<bool(const Answers&)>& done,
               std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (!done(answers_)) {
      if (std::chrono::steady_clock::now() > deadline) return false;
      zmq::pollitem_t item{answers_socket_.handle(), 0, ZMQ_POLLIN, 0};
      zmq::poll(&item, 1, 50ms);
      if (!(item.revents & ZMQ_POLLIN)) continue;
      zmq::message_t topic, payload;
      (void)answers_socket_.recv(topic);
      (void)answers_socket_.recv(payload);
      const std::string_view bytes(static_cast<const char*>(payload.data()), payload.size());
      if (topic.to_string_view() == tp::kRefinedTopic) {
        auto r = tp::DecodeRefined(bytes);
        EXPECT_TRUE(r) << r.error().message;
        if (r) answers_.refined[r.value().stream].push_back(r.value());
      } else if (topic.to_string_view() == tp::kStatsTopic) {
        auto s = tp::DecodeStats(bytes);
        EXPECT_TRUE(s) << s.error().message;
        if (s) answers_.stats.push_back(s.value());
      } else {
        auto r = tp::DecodeReady(bytes);
        EXPECT_TRUE(r) << r.error().message;
        if (r) answers_.ready.push_back(r.value());
      }
    }
    return true;
  }

  /// The sum of one counter over every stats message so far.
  std::uint64_t Count(std::map<std::string, std::uint64_t> tp::StatsMsg::*field,
                      const std::string& name) const {
    std::uint64_t n = 0;
    for (const tp::StatsMsg& s : answers_.stats) {
      const auto it = (s.*field).find(name);
      if (it != (s.*field).end()) n += it->second;
    }
    return n;
  }

  const Answers& answers() const { return answers_; }
  filter::ObjectLibrary& objects() { return objects_; }

 private:
  void WaitForSubscriber() {
    zmq::pollitem_t item{frames_.handle(), 0, ZMQ_POLLIN, 0};
    for (int i = 0; i < 200; ++i) {
      zmq::poll(&item, 1, 50ms);
      if (item.revents & ZMQ_POLLIN) {
        zmq::message_t subscription;
        (void)frames_.recv(subscription);
        return;
      }
    }
    FAIL() << "the service never subscribed to the frames";
  }

  zmq::context_t context_{1};
  zmq::socket_t frames_;
  zmq::socket_t answers_socket_;
  HandSet hands_;
  RayDevice device_;
  filter::ObjectLibrary objects_{device_};
  filter::RefinerOptions refiner_;
  std::unique_ptr<RefineService> service_;
  std::atomic<bool> stop_{false};
  std::thread runner_;
  Answers answers_;
};

ServiceOptions AllPolicy(int workers) {
  ServiceOptions o;
  o.workers = workers;
  o.queue = QueuePolicy::kAll;
  return o;
}

TEST(RefineServiceTest, FourStreamsOnTwoWorkersAreEachAnsweredCompletelyAndInOrder) {
  ServiceHarness h(AllPolicy(2));
  constexpr int kFrames = 12;
  const std::vector<std::string> streams = {"a", "b", "c", "d"};
  for (int t = 0; t < kFrames; ++t) {
    for (const std::string& s : streams) h.SendFrame(s, t, 1'000'000'000 + t * kFrameNs);
  }
  ASSERT_TRUE(h.Collect([&](const auto& a) { return a.total() == streams.size() * kFrames; }, 60s))
      << h.answers().total() << " answers";
  for (const std::string& s : streams) {
    const auto& answers = h.answers().refined.at(s);
    ASSERT_EQ(answers.size(), static_cast<std::size_t>(kFrames)) << s;
    for (int t = 0; t < kFrames; ++t) {
      const tp::RefinedMsg& m = answers[t];
      EXPECT_EQ(m.seq, static_cast<std::uint64_t>(t)) << s;
      EXPECT_GE(m.latency.total_ns, m.latency.decode_ns + m.latency.queue_ns + m.latency.fit_ns);
      EXPECT_EQ(m.status == tp::RefineStatus::kPassthrough, m.reason == "warmup") << s << t;
    }
    EXPECT_EQ(answers.back().status, tp::RefineStatus::kRefined) << s;
  }
  ASSERT_TRUE(h.Collect([&](const auto&) { return h.Count(&tp::StatsMsg::streams, "opened") == 4; },
                        5s));
  const tp::ReadyMsg& ready = h.answers().ready.front();
  EXPECT_EQ(ready.workers, 2u);
  EXPECT_EQ(ready.queue_policy, "all");
  EXPECT_EQ(ready.shard_count, 1u);
  EXPECT_TRUE(h.Collect([](const auto& a) { return a.stats.back().socket.at("received") >= 48; },
                        5s));
}

TEST(RefineServiceTest, ARepeatedOrBackwardFrameIsRejectedAndCountedAndTheStreamGoesOn) {
  ServiceHarness h(AllPolicy(1));
  const std::int64_t t0 = 1'000'000'000;
  h.SendFrame("s", 0, t0);
  h.SendFrame("s", 1, t0 + kFrameNs);
  h.SendFrame("s", 1, t0 + 2 * kFrameNs);  // the same seq again
  h.SendFrame("s", 2, t0);                 // back in time
  for (int t = 2; t < 6; ++t) h.SendFrame("s", t, t0 + t * kFrameNs);
  ASSERT_TRUE(h.Collect([](const auto& a) { return a.total() == 6; }, 30s));
  ASSERT_TRUE(h.Collect(
      [&](const auto&) {
        return h.Count(&tp::StatsMsg::rejected, "duplicate_seq") == 1 &&
               h.Count(&tp::StatsMsg::rejected, "time_backwards") == 1;
      },
      5s));
  std::vector<std::uint64_t> seqs;
  for (const auto& m : h.answers().refined.at("s")) seqs.push_back(m.seq);
  EXPECT_EQ(seqs, (std::vector<std::uint64_t>{0, 1, 2, 3, 4, 5}));
  // Neither reset the window: the warm-up happened once.
  EXPECT_EQ(h.answers().refined.at("s")[4].status, tp::RefineStatus::kRefined);
}

TEST(RefineServiceTest, PastTheStreamLimitFramesAreEchoedAndIdleStreamsAreEvicted) {
  ServiceOptions o = AllPolicy(1);
  o.max_streams = 2;
  o.stream_idle_s = 0.3;
  ServiceHarness h(o);
  const std::int64_t t0 = 1'000'000'000;
  h.SendFrame("a", 0, t0);
  h.SendFrame("b", 0, t0);
  h.SendFrame("c", 0, t0);
  ASSERT_TRUE(h.Collect([](const auto& a) { return a.total() == 3; }, 30s));
  EXPECT_EQ(h.answers().refined.at("c").front().reason, "stream_limit");
  EXPECT_EQ(h.answers().refined.at("a").front().reason, "warmup");
  ASSERT_TRUE(h.Collect([&](const auto&) { return h.Count(&tp::StatsMsg::streams, "evicted") == 2; },
                        5s));
  EXPECT_EQ(h.answers().stats.back().streams.at("active"), 0u);
  EXPECT_EQ(h.Count(&tp::StatsMsg::streams, "over_limit"), 1u);
  h.SendFrame("c", 1, t0 + kFrameNs);  // a slot is free again
  ASSERT_TRUE(h.Collect([](const auto& a) { return a.refined.at("c").size() == 2; }, 30s));
  EXPECT_EQ(h.answers().refined.at("c").back().reason, "warmup");
}

TEST(RefineServiceTest, TheOneEuroMethodOnlySmoothsEachStreamsHand) {
  ServiceOptions o = AllPolicy(1);
  o.method = StreamMethod::kOneEuro;
  ServiceHarness h(o);
  for (int t = 0; t < 6; ++t) h.SendFrame("s", t, 1'000'000'000 + t * kFrameNs);
  ASSERT_TRUE(h.Collect([](const auto& a) { return a.total() == 6; }, 30s));
  const auto& answers = h.answers().refined.at("s");
  for (const tp::RefinedMsg& m : answers) {
    EXPECT_EQ(m.status, tp::RefineStatus::kPassthrough);
    EXPECT_EQ(m.reason, "one_euro");
    EXPECT_EQ(m.latency.field_ns, 0);  // no field, no network, no fit
    EXPECT_EQ(m.latency.fit_ns, 0);
  }
  EXPECT_DOUBLE_EQ(answers[0].hand.trans[1], 0.055);  // the first frame passes through
  // The tracker's hand rises 0.5 mm a frame; the filtered one follows it, a little behind.
  EXPECT_GT(answers[5].hand.trans[1], answers[1].hand.trans[1]);
  EXPECT_LE(answers[5].hand.trans[1], 0.055 + 0.0005 * 5 + 1e-12);
  EXPECT_EQ(h.answers().ready.front().queue_policy, "all");
  EXPECT_EQ(StreamMethodName(StreamMethod::kOneEuro), "one_euro");
  EXPECT_EQ(ParseStreamMethod("one_euro"), StreamMethod::kOneEuro);
  EXPECT_EQ(ParseStreamMethod("refiner"), StreamMethod::kRefiner);
  EXPECT_EQ(ParseStreamMethod("kalman"), std::nullopt);
}

TEST(RefineServiceTest, FramesWithoutAKnownObjectPassThroughAndARegisteredMeshReachesTheStream) {
  ServiceHarness h(AllPolicy(1));
  const std::int64_t t0 = 1'000'000'000;
  int seq = 0;
  const auto send = [&](const std::string& object) {
    h.SendFrame("s", seq, t0 + seq * kFrameNs, object);
    ++seq;
  };
  send("");
  send("ghost");
  for (int i = 0; i < 4; ++i) send("sphere");
  ASSERT_TRUE(h.Collect([](const auto& a) { return a.total() == 6; }, 30s));
  const auto& answers = h.answers().refined.at("s");
  EXPECT_EQ(answers[0].reason, "no_object");
  EXPECT_EQ(answers[1].reason, "unknown_object");
  EXPECT_EQ(answers[5].status, tp::RefineStatus::kRefined);

  // The same id registered again in-band: the stream's next frame starts a new window on it.
  const auto before = h.objects().Find("sphere");
  tp::ObjectMsg box;
  box.id = "sphere";
  box.mesh = MakeBox(Vec3f(0.03f, 0.03f, 0.03f));
  h.Send(tp::kObjectTopic, tp::Encode(box));
  for (int i = 0; i < 100 && h.objects().Find("sphere") == before; ++i) {
    std::this_thread::sleep_for(20ms);
  }
  ASSERT_NE(h.objects().Find("sphere"), before) << "the mesh was never registered";
  send("sphere");
  ASSERT_TRUE(h.Collect([](const auto& a) { return a.total() == 7; }, 30s));
  EXPECT_EQ(h.answers().refined.at("s").back().reason, "warmup");
}

}  // namespace
}  // namespace toch::service
