#include "toch/eval/wire_load.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <stdexcept>
#include <utility>
#include <zmq.hpp>

#include "toch/filter/latency.h"
#include "toch/transports/codec.h"
#include "toch/transports/transport_error.h"

namespace toch::eval {

using filter::PercentileOfSorted;

Status LoadPlan::Validate() const {
  if (!(rate_hz > 0.0 && std::isfinite(rate_hz))) {
    return ViolatedConstraint("LoadPlan::rate_hz", rate_hz, "> 0");
  }
  if (streams < 1) {
    return ViolatedConstraint("LoadPlan::streams", streams, ">= 1");
  }
  if (!(duration_s > 0.0 && std::isfinite(duration_s)) || duration_s * rate_hz < 1.0) {
    return ViolatedConstraint("LoadPlan::duration_s", duration_s, "at least one frame at rate_hz");
  }
  return Status::Ok();
}

std::int64_t SteadyNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

Load MakeLoad(const std::vector<transports::FrameMsg>& frames, const LoadPlan& plan,
              const std::string& stream_prefix) {
  if (Status s = plan.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  if (frames.empty()) throw std::invalid_argument("MakeLoad: no frames to cycle through");
  const auto per_stream = static_cast<std::int64_t>(std::floor(plan.duration_s * plan.rate_hz));
  const double period_ns = 1e9 / plan.rate_hz;
  Load load;
  std::vector<std::pair<std::int64_t, replay::CapturedMessage>> timed;
  for (int k = 0; k < plan.streams; ++k) {
    // Each stream starts elsewhere in the sequence, so that the streams differ.
    const std::size_t shift =
        frames.size() * static_cast<std::size_t>(k) / static_cast<std::size_t>(plan.streams);
    for (std::int64_t i = 0; i < per_stream; ++i) {
      transports::FrameMsg m = frames[(static_cast<std::size_t>(i) + shift) % frames.size()];
      m.stream = stream_prefix + std::to_string(k);
      m.seq = static_cast<std::uint64_t>(i);
      m.t_ns = static_cast<std::int64_t>(std::llround(
          (static_cast<double>(i) + static_cast<double>(k) / plan.streams) * period_ns));
      load.planned.push_back({m.stream, m.seq, m.t_ns});
      timed.emplace_back(m.t_ns, replay::CapturedMessage{std::string(transports::kFrameTopic),
                                                         m.t_ns, transports::Encode(m)});
    }
  }
  std::stable_sort(timed.begin(), timed.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  std::stable_sort(
      load.planned.begin(), load.planned.end(),
      [](const PlannedFrame& a, const PlannedFrame& b) { return a.due_ns < b.due_ns; });
  for (auto& [due, message] : timed) load.messages.push_back(std::move(message));
  return load;
}

ReceiptCollector::ReceiptCollector(const std::string& endpoint)
    : thread_([this, endpoint] { Run(endpoint); }) {}

ReceiptCollector::~ReceiptCollector() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}

std::vector<Receipt> ReceiptCollector::Stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  return std::move(receipts_);
}

void ReceiptCollector::Run(const std::string& endpoint) {
  zmq::context_t context(1);
  zmq::socket_t socket(context, zmq::socket_type::sub);
  socket.set(zmq::sockopt::linger, 0);
  socket.set(zmq::sockopt::rcvhwm, 0);  // the benchmark counts the service's drops, not its own
  socket.set(zmq::sockopt::subscribe, std::string(transports::kRefinedTopic));
  socket.set(zmq::sockopt::subscribe, std::string(transports::kReadyTopic));
  socket.connect(endpoint);
  zmq::pollitem_t item{socket.handle(), 0, ZMQ_POLLIN, 0};
  while (!stop_) {
    zmq::poll(&item, 1, std::chrono::milliseconds(20));
    while (item.revents & ZMQ_POLLIN) {
      zmq::message_t topic, payload;
      if (!socket.recv(topic, zmq::recv_flags::dontwait)) break;
      const std::int64_t now = SteadyNowNs();
      if (!topic.more() || !socket.recv(payload, zmq::recv_flags::none)) break;
      if (topic.to_string_view() == transports::kReadyTopic) {
        ready_ = true;
        continue;
      }
      const auto refined = transports::DecodeRefined(
          std::string_view(static_cast<const char*>(payload.data()), payload.size()));
      if (!refined) continue;
      const transports::RefinedMsg& msg = refined.value();
      std::string status(transports::RefineStatusName(msg.status));
      if (!msg.reason.empty()) status += " (" + msg.reason + ")";
      receipts_.push_back({msg.stream, msg.seq, msg.latency, now, std::move(status)});
      ++count_;
    }
  }
}

LoadResult Measure(const std::vector<PlannedFrame>& planned, std::int64_t start_ns,
                   const std::vector<Receipt>& receipts, double duration_s) {
  std::map<std::pair<std::string, std::uint64_t>, const Receipt*> first;
  for (const Receipt& r : receipts) first.emplace(std::make_pair(r.stream, r.seq), &r);
  LoadResult out;
  out.sent = static_cast<std::int64_t>(planned.size());
  std::map<std::string, std::vector<double>> stages;
  const auto add = [&](const char* stage, std::int64_t ns) {
    if (ns > 0 || std::string_view(stage) == "queue") stages[stage].push_back(1e-6 * ns);
  };
  for (const PlannedFrame& p : planned) {
    const auto it = first.find({p.stream, p.seq});
    if (it == first.end()) continue;
    out.latencies_ms.push_back(1e-6 *
                               static_cast<double>(it->second->steady_ns - (start_ns + p.due_ns)));
    ++out.statuses[it->second->status];
    const transports::StageLatenciesNs& l = it->second->latency;
    add("decode", l.decode_ns);
    add("queue", l.queue_ns);
    add("field", l.field_ns);
    add("net", l.network_ns);
    add("fit", l.fit_ns);
    add("total", l.total_ns);
  }
  out.answered = static_cast<std::int64_t>(out.latencies_ms.size());
  out.drops = out.sent - out.answered;
  std::vector<double> sorted = out.latencies_ms;
  std::sort(sorted.begin(), sorted.end());
  for (auto& [stage, ms] : stages) {
    std::sort(ms.begin(), ms.end());
    out.service_ms[stage] = {PercentileOfSorted(ms, 0.5), PercentileOfSorted(ms, 0.99)};
  }
  out.p50_ms = PercentileOfSorted(sorted, 0.5);
  out.p90_ms = PercentileOfSorted(sorted, 0.9);
  out.p99_ms = PercentileOfSorted(sorted, 0.99);
  out.p999_ms = PercentileOfSorted(sorted, 0.999);
  out.max_ms = sorted.empty() ? 0.0 : sorted.back();
  out.throughput_fps = duration_s > 0.0 ? static_cast<double>(out.answered) / duration_s : 0.0;
  return out;
}

std::int64_t LoadResult::degraded() const {
  std::int64_t n = 0;
  for (const auto& [status, count] : statuses) {
    if (status.rfind("degraded", 0) == 0) n += count;
  }
  return n;
}

bool LoadResult::Sustained() const {
  if (drops > 0 || latencies_ms.size() < 8) return drops == 0 && !latencies_ms.empty();
  const std::size_t quarter = latencies_ms.size() / 4;
  std::vector<double> head(latencies_ms.begin(), latencies_ms.begin() + quarter);
  std::vector<double> tail(latencies_ms.end() - quarter, latencies_ms.end());
  std::sort(head.begin(), head.end());
  std::sort(tail.begin(), tail.end());
  const double first = PercentileOfSorted(head, 0.99);
  return PercentileOfSorted(tail, 0.99) <= std::max(2.0 * first, first + 20.0);
}

}  // namespace toch::eval
