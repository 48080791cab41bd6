#pragma once

/// `toch refine`'s service: tracked frames in over ZeroMQ, corrected frames out, many streams at
/// once.
///
///   SUB socket ─► receiver thread: decode, order check, shard, stream limit
///        ├─► registrar thread: in-band meshes (`object`), prepared off the receive path
///        └─► worker k (stream pinned by hash): bounded queue ─► filter::Refiner ─┐
///   PUB socket ◄── publisher thread ◄── refined, stats, ready ◄──────────────────┘
///
/// **Workers.** `workers` threads; a stream is pinned to worker `StreamHash(id) mod workers`, so
/// its window lives in one place and one slow stream delays only the streams of its worker.
/// Each stream has its own queue under the service's `QueuePolicy` (stream_queue.h); a worker
/// takes its streams' frames round-robin.
///
/// **Models loaded once.** The denoiser's weights are loaded in the constructor and shared by
/// every stream's refiner: a new stream costs no load time.
///
/// **Streams.** A stream opens with its first frame and is evicted after `stream_idle_s` without
/// one (its lookahead frames flushed first). At most `max_streams` are open; a frame of a new
/// stream beyond that is answered at once with the tracker's own hand, `passthrough`
/// (`stream_limit`), and keeps no state. Memory is therefore bounded by `max_streams`.
///
/// **Order.** Per stream, a repeated `seq` or a time that does not move forward is rejected and
/// counted (frame_order.h); it never reaches the refiner.
///
/// **Method.** `kRefiner` (the product) or `kOneEuro` (a baseline behind the same transport).
///
/// **Latency.** Each frame is timed from its receipt off the socket: `decode`, `queue` (waiting
/// for its worker), the refiner's stages, and `total` over all of them.
///
/// **Stats and readiness.** Every `stats_interval_s`, `stats` (counters, drops by reason, the
/// streams, the socket's counters, the stage percentiles) and `ready` (transports/messages.h)
/// go out. `ready` also goes out once at start, so that a client can wait for it.
///
/// Every failure of one message is counted by reason and logged; the service goes on.

#include <atomic>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "toch/core/hand_set.h"
#include "toch/core/raycast.h"
#include "toch/core/status.h"
#include "toch/filter/refiner.h"
#include "toch/service/stream_queue.h"
#include "toch/service/stream_shard.h"
#include "toch/transports/curve.h"

namespace toch::service {

/// What each stream's frames go through.
enum class StreamMethod {
  /// The refiner: the field, the denoiser and the fit (filter/refiner.h).
  kRefiner,
  /// Only a One Euro filter on the tracker's hand in the world frame (the refiner's
  /// `free_hand_smoothing`), answered as `passthrough` with reason `one_euro`: the floor that a
  /// streaming user compares the refiner against, and the cost of the transport and the codec
  /// alone. A hand given as points is echoed.
  kOneEuro,
};

/// "refiner" or "one_euro".
std::string_view StreamMethodName(StreamMethod method);
/// The method `StreamMethodName` names `name`, or none.
std::optional<StreamMethod> ParseStreamMethod(std::string_view name);

struct ServiceOptions {
  /// The trackers' frames: connect to a publisher (the default) or bind for publishers.
  std::string input = "tcp://127.0.0.1:5555";
  bool input_bind = false;
  /// The refined frames, stats and readiness.
  std::string output = "tcp://127.0.0.1:5556";
  bool output_bind = true;
  /// Largest message accepted on the input, bytes; a peer that sends a larger one is
  /// disconnected, and the link comes back by itself (zmq_endpoints.h).
  std::int64_t max_message_bytes = std::int64_t{64} << 20;
  /// CURVE encryption and authentication (curve.h), off when empty: the service is the CURVE
  /// server on both of its sockets, and trackers and consumers are its clients.
  std::optional<transports::CurveOptions> curve;
  double stats_interval_s = 1.0;
  /// Worker threads; 0: one per core.
  int workers = 0;
  QueuePolicy queue = QueuePolicy::kLatest;
  StreamMethod method = StreamMethod::kRefiner;
  /// Frames waiting per stream under `kAll`.
  int queue_capacity = 1024;
  /// Streams open at once.
  int max_streams = 64;
  /// A stream without a frame for this long is evicted, seconds.
  double stream_idle_s = 10.0;
  StreamShard shard;
  /// Samples drawn on each object registered in-band, and their seed.
  int object_points = 2000;
  std::uint64_t object_seed = 0;

  /// Names the first option out of range and the rule it breaks.
  Status Validate() const;
  /// `workers`, with 0 resolved to the core count.
  int ResolvedWorkers() const;
};

/// When `Run` stops, besides its stop flag.
struct RunLimits {
  /// After this many frames answered (0: never).
  long max_frames = 0;
  /// When no message arrived for this long, seconds (0: never).
  double idle_exit_s = 0.0;
};

struct RunSummary {
  long frames = 0;
  long streams = 0;
};

class RefineService {
 public:
  /// Loads the models and opens both sockets. `objects` holds the meshes registered at start;
  /// in-band registrations add to it. Throws `std::invalid_argument` for invalid options,
  /// `std::runtime_error` for missing weights and `transports::TransportError` for an endpoint
  /// that cannot be opened. Precondition: `device` and `objects` outlive the service.
  RefineService(const ServiceOptions& options, const HandSet& hands,
                const filter::RefinerOptions& refiner, const RayDevice& device,
                filter::ObjectLibrary& objects);
  ~RefineService();

  /// Serves until `stop` is set or a limit is reached, then flushes every stream's held frames
  /// and returns. Call once.
  RunSummary Run(const std::atomic<bool>& stop, const RunLimits& limits = {});

  /// The input and output endpoints as bound or connected (a bound `:*` resolved).
  const std::string& input_endpoint() const;
  const std::string& output_endpoint() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace toch::service
