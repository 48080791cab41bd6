#pragma once

// Watches a socket's connections through a ZeroMQ socket monitor, counts what goes wrong, and
// re-connects a connecting socket whose link libzmq has given up on.
//
// libzmq 4.3 reconnects a connecting socket after a connection error (the peer closed, restarted
// or cannot be reached), but not after a protocol error: a message over ZMQ_MAXMSGSIZE, a
// malformed frame or a refused CURVE handshake ends the session for good, and the socket stays
// deaf even once the peer is back. After such a disconnect libzmq reports no retry, so when a
// disconnect is followed by none within a grace period (and a back-off that grows while
// handshakes keep failing), the monitor re-connects the endpoint itself.
//
// The monitor publishes its events on an inproc PAIR socket of the same context; it works only
// while its owner calls `Service` (from the thread that uses the socket). libzmq's I/O thread
// sends the events blocking, so the PAIR's queue is unbounded, and the monitor is stopped before
// the PAIR closes: a full or closed queue would stall every socket of the context. The monitored
// socket must therefore outlive the monitor.

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <zmq.hpp>

#include "toch/transports/zmq_endpoints.h"

namespace toch::transports::internal {

// What `Service` saw, to add to the owner's counters.
struct LinkEvents {
  std::uint64_t disconnects = 0;
  std::uint64_t reconnects = 0;
  std::uint64_t handshake_failures = 0;
};

class LinkMonitor {
 public:
  using Clock = std::chrono::steady_clock;

  // Starts monitoring `socket`, which must not be attached yet. `owner` names the endpoint in
  // logs ("Subscriber"), `max_message_bytes` the socket's limit (-1: none), and `curve_server`
  // whether the socket is a CURVE server (whose failed handshakes are other peers' faults).
  // Throws `zmq::error_t`.
  LinkMonitor(zmq::context_t& context, zmq::socket_t& socket, Attach attach, std::string owner,
              std::int64_t max_message_bytes, bool curve_server);
  // Stops the monitor of the socket, which must still be open.
  ~LinkMonitor();
  LinkMonitor(const LinkMonitor&) = delete;
  LinkMonitor& operator=(const LinkMonitor&) = delete;

  // Names the endpoint once it is attached.
  void SetEndpoint(std::string endpoint) { endpoint_ = std::move(endpoint); }

  // Reads the events waiting, and re-connects `socket` if one is due. Never blocks. Throws
  // `zmq::error_t`.
  LinkEvents Service(zmq::socket_t& socket);

  // When `Service` must next run to re-connect on time; none when no re-connect is pending.
  std::optional<Clock::time_point> due() const { return due_; }

  // The monitor's socket, to poll for events.
  zmq::socket_t& events() { return events_; }

 private:
  void OnEvent(std::uint16_t event, std::uint32_t value, LinkEvents& seen);

  void* monitored_;
  zmq::socket_t events_;
  Attach attach_;
  std::string owner_;
  std::int64_t max_message_bytes_;
  bool curve_server_;
  // Totals since construction; repeated events are logged at counts that are powers of two.
  LinkEvents total_;
  // Whether the latest handshake failed, so that a disconnect is its consequence.
  bool handshake_failed_ = false;
  std::string endpoint_;
  std::optional<Clock::time_point> due_;
  std::chrono::milliseconds backoff_;
};

}  // namespace toch::transports::internal
