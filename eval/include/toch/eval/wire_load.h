#pragma once

/// The end-to-end latency benchmark's load and its measure: what `toch bench --mode e2e` sends to
/// `toch refine` over loopback ZeroMQ, and what it makes of the answers.
///
/// **The load.** A `LoadPlan` is `streams` streams, each at `rate_hz`, for `duration_s`. Frame `i`
/// of stream `k` is due at `i / rate + k / (rate · streams)` seconds after the start of play: the
/// streams are spread evenly over a period, as independent trackers would be. The frames cycle
/// through a tracked sequence; their `seq` counts up and their `t_ns` is their due time, so the
/// refiner sees a continuous stream at the planned rate. The load is written as a `.tochcap`
/// capture (capture.h) that `toch replay --speed 1` plays on its drift-free schedule.
///
/// **The measure.** A frame's latency runs from its *intended* send time, `start + due`, to the
/// receipt of its refined frame, both on the host's steady clock (`CLOCK_MONOTONIC`, shared by
/// the player's process and the receiver's). Timing from the intended rather than the actual send
/// time counts a late send against the system instead of hiding it (coordinated omission). A frame
/// never answered is a drop; a second answer to the same frame is ignored.

#include <atomic>
#include <chrono>
#include <cstdint>
#include <map>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "toch/core/status.h"
#include "toch/replay/capture.h"
#include "toch/transports/messages.h"

namespace toch::eval {

struct LoadPlan {
  double rate_hz = 30.0;
  int streams = 1;
  double duration_s = 10.0;

  /// Ok when the rate and the duration are positive, there is a stream, and the load has at
  /// least one frame; otherwise names the field and the rule.
  Status Validate() const;
};

/// One frame of a load.
struct PlannedFrame {
  std::string stream;
  std::uint64_t seq = 0;
  /// When it is due, nanoseconds after the start of play.
  std::int64_t due_ns = 0;
};

struct Load {
  /// The `frame` messages in order of their due times, `recv_ns` = due time (what the player
  /// schedules by).
  std::vector<replay::CapturedMessage> messages;
  std::vector<PlannedFrame> planned;
};

/// The load of `plan`, cycling through `frames` (one tracked sequence of one object). Stream
/// `k` is named `stream_prefix + k`. Throws `std::invalid_argument` for an invalid plan or no
/// frames.
Load MakeLoad(const std::vector<transports::FrameMsg>& frames, const LoadPlan& plan,
              const std::string& stream_prefix = "bench/");

/// A refined frame as it arrived.
struct Receipt {
  std::string stream;
  std::uint64_t seq = 0;
  /// Its `lat_ns`: the service's own times for it, `total` from the socket to the answer.
  transports::StageLatenciesNs latency;
  /// When it was received, nanoseconds on the steady clock.
  std::int64_t steady_ns = 0;
  /// Its status, with the reason when it has one: "refined", "passthrough (warmup)",
  /// "degraded (budget_exhausted)", ...
  std::string status;
};

/// Receives `refined` messages on a SUB socket of its own, in a thread of its own, from
/// construction until `Stop`.
class ReceiptCollector {
 public:
  /// Connects to `endpoint` (the service's output). Throws `transports::TransportError` when it
  /// cannot.
  explicit ReceiptCollector(const std::string& endpoint);
  ~ReceiptCollector();
  ReceiptCollector(const ReceiptCollector&) = delete;
  ReceiptCollector& operator=(const ReceiptCollector&) = delete;

  /// The refined frames received so far (safe while collecting).
  std::size_t count() const { return count_; }
  /// Whether the service's `ready` came through: the subscription works.
  bool ready() const { return ready_; }
  /// Stops and returns every receipt, in order of arrival.
  std::vector<Receipt> Stop();

 private:
  void Run(const std::string& endpoint);

  std::atomic<bool> stop_{false};
  std::atomic<std::size_t> count_{0};
  std::atomic<bool> ready_{false};
  std::vector<Receipt> receipts_;
  std::thread thread_;
};

/// The latencies of one run, milliseconds.
struct LoadResult {
  std::int64_t sent = 0;
  std::int64_t answered = 0;
  std::int64_t drops = 0;
  double p50_ms = 0.0, p90_ms = 0.0, p99_ms = 0.0, p999_ms = 0.0, max_ms = 0.0;
  /// The service's own stage times (`lat_ns`) at p50 and p99, by the wire's stage names
  /// (`decode`, `queue`, `field`, `net`, `fit`, `total`); a stage that did not run on a frame
  /// (the fit of a passthrough frame) adds no sample.
  std::map<std::string, std::pair<double, double>> service_ms;
  /// Answers per second over the load's duration.
  double throughput_fps = 0.0;
  /// The answered frames by `Receipt::status`.
  std::map<std::string, std::int64_t> statuses;
  /// The answered frames whose status is "degraded", whatever the reason.
  std::int64_t degraded() const;
  /// Every answered frame's latency, in the order of the frames' due times.
  std::vector<double> latencies_ms;

  /// Whether the service kept up: no drop, and the latency of the last quarter of the frames
  /// within `max(2 · p99 of the first quarter, p99 of the first quarter + 20 ms)` at p99 (a queue
  /// that grows all through the run fails this).
  bool Sustained() const;
};

/// The result of a run that played `planned` from `start_ns` (the player's start on the steady
/// clock) and received `receipts`, over `duration_s`. Percentiles are the nearest rank below, as
/// everywhere in the product (filter/latency.h).
LoadResult Measure(const std::vector<PlannedFrame>& planned, std::int64_t start_ns,
                   const std::vector<Receipt>& receipts, double duration_s);

/// Nanoseconds on the steady clock now.
std::int64_t SteadyNowNs();

}  // namespace toch::eval
