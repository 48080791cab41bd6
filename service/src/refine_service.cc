#include "toch/service/refine_service.h"

#include <spdlog/spdlog.h>

#include <chrono>
#include <condition_variable>
#include <deque>
#include <map>
#include <mutex>
#include <random>
#include <set>
#include <thread>
#include <vector>

#include "toch/service/frame_order.h"
#include "toch/service/latency_window.h"
#include "toch/service/wire.h"
#include "toch/transports/codec.h"
#include "toch/transports/log_safe.h"
#include "toch/transports/zmq_endpoints.h"

namespace toch::service {
namespace {

namespace tp = transports;
using Clock = std::chrono::steady_clock;

std::int64_t NanosBetween(Clock::time_point from, Clock::time_point to) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(to - from).count();
}

std::int64_t WallNanos() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

/// The longest rejection message logged, bytes (a reason's text quotes the offending value).
constexpr std::size_t kMaxLoggedBytes = 400;
/// Unknown object ids warned about, at most this many remembered.
constexpr std::size_t kMaxWarnedObjects = 1024;
/// How long the output socket may take at shutdown to deliver what is queued.
constexpr std::chrono::milliseconds kOutputLinger{2000};
/// In-band meshes waiting for the registrar; more are dropped and counted.
constexpr std::size_t kMaxPendingObjects = 16;

/// One frame on its way to its stream's refiner.
struct Job {
  filter::StreamFrame frame;
  std::int64_t decode_ns = 0;
  /// When its decoding ended: the queue stage starts here.
  Clock::time_point decoded;
};

/// Messages for the PUB socket, from every thread to the publisher thread.
class Outbox {
 public:
  void Push(std::string_view topic, std::string payload) {
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      messages_.emplace_back(std::string(topic), std::move(payload));
    }
    ready_.notify_one();
  }
  /// Waits for messages and moves them all into `out`; false once closed and drained.
  bool Take(std::deque<std::pair<std::string, std::string>>& out) {
    std::unique_lock<std::mutex> lock(mutex_);
    ready_.wait(lock, [&] { return closed_ || !messages_.empty(); });
    out.swap(messages_);
    return !out.empty() || !closed_;
  }
  void Close() {
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      closed_ = true;
    }
    ready_.notify_one();
  }

 private:
  std::mutex mutex_;
  std::condition_variable ready_;
  std::deque<std::pair<std::string, std::string>> messages_;
  bool closed_ = false;
};

/// What every thread counts, taken once per stats interval.
class Counters {
 public:
  void Received() { Add([](tp::StatsMsg& s) { ++s.received; }); }
  /// `what` may quote the wire: it is logged escaped (log_safe.h).
  void Reject(const std::string& reason, const std::string& what) {
    Add([&](tp::StatsMsg& s) { ++s.rejected[reason]; });
    spdlog::warn("rejected a message ({}): {}", reason, tp::LogSafe(what, kMaxLoggedBytes));
  }
  void Drop(const std::string& reason) {
    Add([&](tp::StatsMsg& s) { ++s.dropped[reason]; });
  }
  void Stream(const std::string& event) {
    Add([&](tp::StatsMsg& s) { ++s.streams[event]; });
  }
  void Published(const tp::StageLatenciesNs& latency) {
    const std::lock_guard<std::mutex> lock(mutex_);
    ++window_.published;
    latencies_.Add(latency);
  }
  /// The window's counters and percentiles; a new window starts.
  tp::StatsMsg Take() {
    const std::lock_guard<std::mutex> lock(mutex_);
    tp::StatsMsg out = std::move(window_);
    window_ = tp::StatsMsg();
    out.latency = latencies_.TakePercentiles();
    return out;
  }

 private:
  template <typename F>
  void Add(F&& f) {
    const std::lock_guard<std::mutex> lock(mutex_);
    f(window_);
  }
  std::mutex mutex_;
  tp::StatsMsg window_;
  LatencyWindow latencies_;
};

/// What the workers share, read-only but for the outbox and the counters.
struct Shared {
  const HandSet& hands;
  const RayDevice& device;
  const filter::ObjectLibrary& objects;
  const filter::RefinerOptions& refiner;
  const filter::RefinerModels& models;
  QueuePolicy policy;
  StreamMethod method;
  std::size_t queue_capacity;
  Outbox& outbox;
  Counters& counters;
};

/// One worker thread and the streams pinned to it.
class Worker {
 public:
  explicit Worker(const Shared& shared) : shared_(shared), thread_([this] { Loop(); }) {}
  ~Worker() { Stop(); }

  /// Queues `job` for its stream, opening the stream's queue on its first frame.
  Enqueued Enqueue(Job job) {
    Enqueued result;
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      const std::string name = job.frame.stream;
      auto it = streams_.find(name);
      if (it == streams_.end()) {
        it = streams_.emplace(name, Stream(shared_.policy, shared_.queue_capacity)).first;
      }
      result = it->second.queue.Push(std::move(job));
      if (result != Enqueued::kFull && !it->second.runnable) {
        it->second.runnable = true;
        runnable_.push_back(name);
      }
    }
    wake_.notify_one();
    return result;
  }

  /// Closes `stream` once its queued frames are answered: its held frames go out, its refiner
  /// is freed.
  void Evict(const std::string& stream) {
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      evictions_.push_back(stream);
    }
    wake_.notify_one();
  }

  /// Answers every queued frame, flushes every stream and joins.
  void Stop() {
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      stopping_ = true;
    }
    wake_.notify_one();
    if (thread_.joinable()) thread_.join();
  }

 private:
  struct Stream {
    Stream(QueuePolicy policy, std::size_t capacity) : queue(policy, capacity) {}
    StreamQueue<Job> queue;
    bool runnable = false;
    /// Touched by the worker thread only: the stream's refiner, or its One Euro filter.
    std::unique_ptr<filter::Refiner> refiner;
    std::unique_ptr<filter::HandOneEuroFilter> one_euro;
  };

  void Loop() {
    std::unique_lock<std::mutex> lock(mutex_);
    for (;;) {
      wake_.wait(lock,
                 [&] { return stopping_ || !runnable_.empty() || !evictions_.empty(); });
      if (!runnable_.empty()) {
        const std::string name = runnable_.front();
        runnable_.pop_front();
        Stream& stream = streams_.at(name);
        Job job = stream.queue.Pop();
        if (stream.queue.empty()) {
          stream.runnable = false;
        } else {
          runnable_.push_back(name);  // Round-robin between this worker's streams.
        }
        lock.unlock();
        Process(stream, std::move(job));
        lock.lock();
      } else if (!evictions_.empty()) {
        const std::string name = evictions_.front();
        evictions_.pop_front();
        auto it = streams_.find(name);
        if (it == streams_.end() || it->second.runnable) continue;
        auto node = streams_.extract(it);
        lock.unlock();
        Flush(node.mapped());
        lock.lock();
      } else {
        for (auto& [name, stream] : streams_) Flush(stream);
        return;
      }
    }
  }

  void Process(Stream& stream, Job job) {
    const std::int64_t queue_ns = NanosBetween(job.decoded, Clock::now());
    if (shared_.method == StreamMethod::kOneEuro) {
      SmoothOnly(stream, job, queue_ns);
      return;
    }
    try {
      if (!stream.refiner) {
        stream.refiner = std::make_unique<filter::Refiner>(
            shared_.hands, shared_.device, shared_.objects, shared_.refiner, shared_.models);
      }
      for (const filter::RefinedFrame& f : stream.refiner->Push(job.frame)) {
        Publish(ToRefinedMsg(f, {job.decode_ns, queue_ns}));
      }
    } catch (const std::exception& e) {
      // A frame the refiner cannot take costs its stream the window, never the service.
      shared_.counters.Reject("refiner_error", e.what());
      stream.refiner.reset();
    }
  }

  void SmoothOnly(Stream& stream, const Job& job, std::int64_t queue_ns) {
    const auto start = Clock::now();
    filter::StreamFrame smoothed = job.frame;
    if (!smoothed.observation) {
      if (!stream.one_euro) {
        stream.one_euro =
            std::make_unique<filter::HandOneEuroFilter>(shared_.refiner.free_hand_smoothing);
      }
      smoothed.hand = stream.one_euro->Filter(job.frame.hand, job.frame.t_ns);
    }
    Publish(EchoedMsg(smoothed, "one_euro", {job.decode_ns, queue_ns},
                      job.decode_ns + queue_ns + NanosBetween(start, Clock::now())));
  }

  void Flush(Stream& stream) {
    if (!stream.refiner) return;
    try {
      for (const filter::RefinedFrame& f : stream.refiner->Flush()) Publish(ToRefinedMsg(f));
    } catch (const std::exception& e) {
      shared_.counters.Reject("refiner_error", e.what());
    }
    stream.refiner.reset();
  }

  void Publish(const tp::RefinedMsg& msg) {
    shared_.outbox.Push(tp::kRefinedTopic, tp::Encode(msg));
    shared_.counters.Published(msg.latency);
  }

  const Shared& shared_;
  std::mutex mutex_;
  std::condition_variable wake_;
  std::map<std::string, Stream> streams_;
  std::deque<std::string> runnable_;
  std::deque<std::string> evictions_;
  bool stopping_ = false;
  std::thread thread_;
};

/// Prepares in-band meshes off the receive path: a large mesh takes seconds to repair and sample.
class Registrar {
 public:
  Registrar(filter::ObjectLibrary& objects, const ServiceOptions& options, Counters& counters)
      : objects_(objects), options_(options), counters_(counters), thread_([this] { Loop(); }) {}
  ~Registrar() { Stop(); }

  void Push(std::string payload) {
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      if (pending_.size() >= kMaxPendingObjects) {
        counters_.Drop("object_backlog");
        return;
      }
      pending_.push_back(std::move(payload));
    }
    wake_.notify_one();
  }

  void Stop() {
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      stopping_ = true;
    }
    wake_.notify_one();
    if (thread_.joinable()) thread_.join();
  }

 private:
  void Loop() {
    std::unique_lock<std::mutex> lock(mutex_);
    for (;;) {
      wake_.wait(lock, [&] { return stopping_ || !pending_.empty(); });
      if (pending_.empty()) return;
      std::string payload = std::move(pending_.front());
      pending_.pop_front();
      lock.unlock();
      Register(payload);
      lock.lock();
    }
  }

  void Register(const std::string& payload) {
    auto decoded = tp::DecodeObject(payload);
    if (!decoded) {
      counters_.Reject(std::string(tp::DecodeReasonName(decoded.error().reason)),
                       decoded.error().message);
      return;
    }
    const tp::ObjectMsg& msg = decoded.value();
    try {
      objects_.Add(msg.id, msg.mesh, options_.object_points, options_.object_seed);
      spdlog::info("registered object '{}' ({} faces)", tp::LogSafe(msg.id), msg.mesh.faces.rows());
    } catch (const std::exception& e) {
      // A mesh the library refuses (no volume) or cannot prepare costs only its registration.
      counters_.Reject("bad_object", e.what());
    }
  }

  filter::ObjectLibrary& objects_;
  const ServiceOptions& options_;
  Counters& counters_;
  std::mutex mutex_;
  std::condition_variable wake_;
  std::deque<std::string> pending_;
  bool stopping_ = false;
  std::thread thread_;
};

tp::Subscriber::Options SubscriberOptions(const ServiceOptions& o) {
  tp::Subscriber::Options s;
  s.attach = o.input_bind ? tp::Attach::kBind : tp::Attach::kConnect;
  s.max_message_bytes = o.max_message_bytes;
  s.curve = o.curve;
  return s;
}

tp::Publisher::Options PublisherOptions(const ServiceOptions& o) {
  tp::Publisher::Options p;
  p.attach = o.output_bind ? tp::Attach::kBind : tp::Attach::kConnect;
  p.curve = o.curve;
  // The last answers, published as the service stops, still reach their subscribers.
  p.linger = kOutputLinger;
  return p;
}

}  // namespace

Status ServiceOptions::Validate() const {
  if (input.empty()) {
    return ViolatedConstraint("ServiceOptions::input", "''",
                              "an endpoint such as tcp://127.0.0.1:5555");
  }
  if (output.empty()) {
    return ViolatedConstraint("ServiceOptions::output", "''",
                              "an endpoint such as tcp://127.0.0.1:5556");
  }
  if (!(max_message_bytes > 0 || max_message_bytes == -1)) {
    return ViolatedConstraint("ServiceOptions::max_message_bytes", max_message_bytes,
                              "> 0, or -1 for none");
  }
  if (!(stats_interval_s > 0.0)) {
    return ViolatedConstraint("ServiceOptions::stats_interval_s", stats_interval_s, "> 0");
  }
  if (workers < 0 || workers > 256) {
    return ViolatedConstraint("ServiceOptions::workers", workers, "0 (one per core) to 256");
  }
  if (queue_capacity < 1) {
    return ViolatedConstraint("ServiceOptions::queue_capacity", queue_capacity, ">= 1");
  }
  if (max_streams < 1) {
    return ViolatedConstraint("ServiceOptions::max_streams", max_streams, ">= 1");
  }
  if (!(stream_idle_s > 0.0)) {
    return ViolatedConstraint("ServiceOptions::stream_idle_s", stream_idle_s, "> 0");
  }
  if (object_points < 1) {
    return ViolatedConstraint("ServiceOptions::object_points", object_points, ">= 1");
  }
  if (curve) {
    if (curve->role != transports::CurveRole::kServer) {
      return ViolatedConstraint("ServiceOptions::curve.role", "client",
                                "server: the service is the CURVE server");
    }
    if (Status s = curve->Validate(); !s.ok()) return s;
  }
  return shard.Validate();
}

std::string_view StreamMethodName(StreamMethod method) {
  return method == StreamMethod::kOneEuro ? "one_euro" : "refiner";
}

std::optional<StreamMethod> ParseStreamMethod(std::string_view name) {
  for (const StreamMethod method : {StreamMethod::kRefiner, StreamMethod::kOneEuro}) {
    if (name == StreamMethodName(method)) return method;
  }
  return std::nullopt;
}

int ServiceOptions::ResolvedWorkers() const {
  if (workers > 0) return workers;
  return std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

struct RefineService::Impl {
  Impl(const ServiceOptions& o, const HandSet& h, const filter::RefinerOptions& r,
       const RayDevice& d, filter::ObjectLibrary& objs)
      : options(o),
        hands(h),
        refiner(r),
        device(d),
        objects(objs),
        models(filter::RefinerModels::Load(r)),
        context(1),
        sub(context, o.input, {std::string(tp::kFrameTopic), std::string(tp::kObjectTopic)},
            SubscriberOptions(o)),
        pub(context, o.output, PublisherOptions(o)),
        instance(std::random_device{}() * 0x100000000ull + std::random_device{}()) {}

  void PublishReady() {
    tp::ReadyMsg ready;
    ready.t_ns = WallNanos();
    ready.instance = instance;
    ready.workers = static_cast<std::uint32_t>(workers.size());
    ready.queue_policy = std::string(QueuePolicyName(options.queue));
    ready.shard_index = options.shard.index;
    ready.shard_count = options.shard.count;
    outbox.Push(tp::kReadyTopic, tp::Encode(ready));
  }

  void PublishStats(std::int64_t window_ns) {
    tp::StatsMsg stats = counters.Take();
    stats.t_ns = WallNanos();
    stats.window_ns = std::max<std::int64_t>(window_ns, 1);
    stats.streams["active"] = streams.size();
    const tp::Subscriber::Counters& socket = sub.counters();
    stats.socket["received"] = socket.received;
    stats.socket["malformed"] = socket.malformed;
    stats.socket["other_topic"] = socket.other_topic;
    stats.socket["disconnects"] = socket.disconnects;
    stats.socket["reconnects"] = socket.reconnects;
    stats.socket["handshake_failures"] = socket.handshake_failures;
    stats.socket["not_ours"] = not_ours;
    outbox.Push(tp::kStatsTopic, tp::Encode(stats));
  }

  /// The worker of `stream`: its hash, past the shard's part of it.
  Worker& WorkerOf(const std::string& stream) {
    const std::uint64_t h = StreamHash(stream) / options.shard.count;
    return *workers[h % workers.size()];
  }

  void HandleFrame(const std::string& payload, Clock::time_point received) {
    auto decoded = tp::DecodeFrame(payload, hands);
    const Clock::time_point decoded_at = Clock::now();
    const std::int64_t decode_ns = NanosBetween(received, decoded_at);
    if (!decoded) {
      counters.Reject(std::string(tp::DecodeReasonName(decoded.error().reason)),
                      decoded.error().message);
      return;
    }
    const tp::FrameMsg& msg = decoded.value();
    if (!options.shard.Owns(msg.stream)) {
      ++not_ours;
      return;
    }
    auto it = streams.find(msg.stream);
    if (it == streams.end()) {
      if (static_cast<int>(streams.size()) >= options.max_streams) {
        counters.Stream("over_limit");
        const tp::RefinedMsg echo = EchoedMsg(ToStreamFrame(msg), "stream_limit", {decode_ns, 0},
                                              NanosBetween(received, Clock::now()));
        outbox.Push(tp::kRefinedTopic, tp::Encode(echo));
        counters.Published(echo.latency);
        ++frames;
        return;
      }
      it = streams.emplace(msg.stream, StreamEntry()).first;
      counters.Stream("opened");
    }
    const FrameOrder order = it->second.order.Check(msg.seq, msg.t_ns);
    if (!Accepted(order)) {
      counters.Reject(std::string(FrameOrderReason(order)),
                      "stream '" + msg.stream + "': seq " + std::to_string(msg.seq) + " at t_ns " +
                          std::to_string(msg.t_ns) + " after the stream's previous frame");
      return;
    }
    it->second.last_seen = received;
    WarnOnceIfUnknown(msg.object.id);
    const Enqueued enqueued = WorkerOf(msg.stream).Enqueue({ToStreamFrame(msg), decode_ns, decoded_at});
    if (enqueued == Enqueued::kSuperseded) counters.Drop("superseded");
    if (enqueued == Enqueued::kFull) counters.Drop("queue_full");
    ++frames;
  }

  void WarnOnceIfUnknown(const std::string& object_id) {
    if (object_id.empty() || objects.Find(object_id) != nullptr) return;
    if (warned_objects.size() >= kMaxWarnedObjects || !warned_objects.insert(object_id).second) {
      return;
    }
    spdlog::warn(
        "frames name the unknown object '{}': their hands are passed through (smoothed) until "
        "it is registered; register its mesh with --object {}=PATH, under objects: in the "
        "config, or with an object message",
        tp::LogSafe(object_id), tp::LogSafe(object_id));
  }

  void EvictIdle(Clock::time_point now) {
    const auto idle = std::chrono::duration<double>(options.stream_idle_s);
    for (auto it = streams.begin(); it != streams.end();) {
      if (now - it->second.last_seen > idle) {
        WorkerOf(it->first).Evict(it->first);
        counters.Stream("evicted");
        it = streams.erase(it);
      } else {
        ++it;
      }
    }
  }

  struct StreamEntry {
    StreamOrder order;
    Clock::time_point last_seen = Clock::now();
  };

  ServiceOptions options;
  const HandSet& hands;
  filter::RefinerOptions refiner;
  const RayDevice& device;
  filter::ObjectLibrary& objects;
  filter::RefinerModels models;
  zmq::context_t context;
  tp::Subscriber sub;
  tp::Publisher pub;
  std::uint64_t instance;
  Outbox outbox;
  Counters counters;
  std::vector<std::unique_ptr<Worker>> workers;
  std::map<std::string, StreamEntry> streams;
  std::set<std::string> warned_objects;
  std::uint64_t not_ours = 0;
  long frames = 0;
};

RefineService::RefineService(const ServiceOptions& options, const HandSet& hands,
                             const filter::RefinerOptions& refiner, const RayDevice& device,
                             filter::ObjectLibrary& objects) {
  if (Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  if (Status s = refiner.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  impl_ = std::make_unique<Impl>(options, hands, refiner, device, objects);
}

RefineService::~RefineService() = default;

const std::string& RefineService::input_endpoint() const { return impl_->sub.endpoint(); }
const std::string& RefineService::output_endpoint() const { return impl_->pub.endpoint(); }

RunSummary RefineService::Run(const std::atomic<bool>& stop, const RunLimits& limits) {
  Impl& m = *impl_;
  std::thread publisher([&m] {
    std::deque<std::pair<std::string, std::string>> batch;
    while (m.outbox.Take(batch)) {
      for (const auto& [topic, payload] : batch) {
        try {
          m.pub.Publish(topic, payload);
        } catch (const tp::TransportError& e) {
          spdlog::error("cannot publish on {}: {}", m.pub.endpoint(), e.what());
        }
      }
      batch.clear();
    }
  });
  const Shared shared{m.hands,
                      m.device,
                      m.objects,
                      m.refiner,
                      m.models,
                      m.options.queue,
                      m.options.method,
                      static_cast<std::size_t>(m.options.queue_capacity),
                      m.outbox,
                      m.counters};
  const int num_workers = m.options.ResolvedWorkers();
  for (int i = 0; i < num_workers; ++i) m.workers.push_back(std::make_unique<Worker>(shared));
  Registrar registrar(m.objects, m.options, m.counters);
  m.PublishReady();

  const auto interval = std::chrono::duration<double>(m.options.stats_interval_s);
  auto stats_start = Clock::now(), last_message = Clock::now();
  long opened = 0;
  while (!stop && (limits.max_frames == 0 || m.frames < limits.max_frames)) {
    std::optional<tp::Received> message;
    try {
      message = m.sub.Receive(std::chrono::milliseconds(20));
    } catch (const tp::TransportError& e) {
      spdlog::error("the input socket failed: {}", e.what());
      break;
    }
    const Clock::time_point now = Clock::now();
    if (message) {
      last_message = now;
      m.counters.Received();
      if (message->topic == tp::kObjectTopic) {
        registrar.Push(std::move(message->payload));
      } else {
        const std::size_t before = m.streams.size();
        m.HandleFrame(message->payload, now);
        if (m.streams.size() > before) ++opened;
      }
    }
    if (now - stats_start >= interval) {
      m.EvictIdle(now);
      m.PublishStats(NanosBetween(stats_start, now));
      m.PublishReady();
      stats_start = now;
    }
    if (limits.idle_exit_s > 0.0 &&
        std::chrono::duration<double>(now - last_message).count() > limits.idle_exit_s) {
      spdlog::info("no message for {} s: exiting", limits.idle_exit_s);
      break;
    }
  }
  for (auto& worker : m.workers) worker->Stop();
  m.workers.clear();
  registrar.Stop();
  m.PublishStats(NanosBetween(stats_start, Clock::now()));
  m.outbox.Close();
  publisher.join();
  return {m.frames, opened};
}

}  // namespace toch::service
