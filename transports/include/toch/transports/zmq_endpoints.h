#pragma once

/// ZeroMQ endpoints for wire v1: a PUB and a SUB socket carrying `[topic, payload]` multipart
/// messages.
///
/// The endpoints move bytes; `codec.h` turns them into messages. Each endpoint owns one socket of a
/// `zmq::context_t` that the caller creates once per process and keeps alive longer than every
/// endpoint made from it. An endpoint is used by one thread at a time, as ZeroMQ sockets are.
///
/// Errors follow cppzmq: "nothing yet" is an empty result, a real failure (an endpoint that
/// cannot be bound, a terminated context) throws `TransportError`. A message of the wrong shape is
/// neither: it is counted and skipped.
///
/// Both endpoints watch their connections (a ZeroMQ socket monitor on an inproc socket of the same
/// context) and count what goes wrong in `counters()`. A connecting endpoint whose link libzmq
/// gives up on (after a message over `max_message_bytes`, a malformed message or a refused
/// handshake, libzmq 4.3 closes the connection and never reconnects) re-connects by itself, after
/// 100 ms, backing off to 5 s while handshakes keep failing; libzmq itself reconnects after a peer
/// closes or restarts. The monitor runs inside `Publish` and `Receive`.
///
/// Sockets are unencrypted unless `Options::curve` is set (`curve.h`); key files are read when the
/// endpoint opens. A CURVE server with `authorized_keys_dir` needs the context's ZAP handler: a
/// thread answering on `inproc://zeromq.zap.01`, started with the first such endpoint of a context
/// and stopped (joined) when the last one is destroyed; the endpoint closes its socket first, so
/// that it never admits a client unchecked. The context must then hold no other ZAP handler.
/// Binding an endpoint that reaches beyond loopback (`endpoint_exposure.h`) without CURVE logs a
/// warning.
///
/// PUB/SUB is lossy by design. A subscriber misses what was published before its subscription
/// reached the publisher (the "slow joiner"), and a publisher drops messages for a subscriber
/// whose queue is full.

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>
#include <zmq.hpp>

#include "toch/core/status.h"
#include "toch/transports/curve.h"
#include "toch/transports/transport_error.h"

namespace toch::transports {

namespace internal {
class LinkMonitor;
class ZapRegistration;
}  // namespace internal

/// Whether a socket binds its endpoint or connects to one bound elsewhere.
enum class Attach { kBind, kConnect };

/// Publishes `[topic, payload]` messages on a PUB socket.
class Publisher {
 public:
  struct Options {
    /// Bind the endpoint (the usual role of a publisher), or connect to a bound forwarder.
    Attach attach = Attach::kBind;
    /// Messages queued per subscriber (ZMQ_SNDHWM); past this, that subscriber's messages are
    /// dropped. 0 means no limit.
    int send_high_water_mark = 1000;
    /// How long closing waits to deliver queued messages (ZMQ_LINGER), milliseconds; 0 drops
    /// them at once, -1 waits for ever.
    std::chrono::milliseconds linger{0};
    /// Largest message accepted from a subscriber (ZMQ_MAXMSGSIZE), bytes: what a PUB socket
    /// receives are subscriptions, a few bytes each. A subscriber that sends a larger one is
    /// disconnected. -1 means no limit.
    std::int64_t max_message_bytes = std::int64_t{64} << 10;
    /// CURVE encryption and authentication (`curve.h`); unset, the socket is unencrypted.
    std::optional<CurveOptions> curve;

    /// Ok when every option is within its range; otherwise an error naming the option, its value
    /// and the rule it breaks. Does not read key files.
    Status Validate() const;
  };

  /// What the socket's links have seen since construction, as of the last `Publish`.
  struct Counters {
    /// Connections to a peer lost, for any reason.
    std::uint64_t disconnects = 0;
    /// Disconnects after which libzmq would not have reconnected, so the publisher (in the
    /// connect role) re-connected its endpoint itself.
    std::uint64_t reconnects = 0;
    /// ZeroMQ handshakes that failed: a peer that is not ZeroMQ, or disagrees on CURVE.
    std::uint64_t handshake_failures = 0;
  };

  /// Opens the socket on `endpoint` (e.g. `tcp://127.0.0.1:*`, `inproc://frames`).
  /// Throws `std::invalid_argument` when `options` are invalid, `KeyFileError` when a CURVE key
  /// file is bad, and `TransportError` when CURVE is unavailable or the endpoint cannot be bound
  /// or connected.
  Publisher(zmq::context_t& context, const std::string& endpoint, const Options& options);
  /// As above, with default options.
  Publisher(zmq::context_t& context, const std::string& endpoint);
  ~Publisher();
  Publisher(Publisher&&) noexcept;
  /// Not assignable: the socket must outlive its monitor, and close before what authorises its
  /// clients.
  Publisher& operator=(Publisher&&) = delete;

  /// Sends one `[topic, payload]` message. Never blocks. Throws `TransportError` when the socket
  /// fails.
  void Publish(std::string_view topic, std::string_view payload);

  const Counters& counters() const { return counters_; }

  /// The endpoint in use: for a bind, as the system resolved it (the chosen port of `tcp://...:*`);
  /// for a connect, as given.
  const std::string& endpoint() const { return endpoint_; }

 private:
  // The socket closes after its monitor stops, and before its ZAP registration ends.
  std::unique_ptr<internal::ZapRegistration> zap_;
  zmq::socket_t socket_;
  std::unique_ptr<internal::LinkMonitor> monitor_;
  std::string endpoint_;
  Counters counters_;
};

/// One message as received.
struct Received {
  std::string topic;
  std::string payload;
};

/// Receives `[topic, payload]` messages of chosen topics on a SUB socket.
class Subscriber {
 public:
  struct Options {
    /// Connect to a publisher's endpoint (the usual role of a subscriber), or bind one that
    /// publishers connect to.
    Attach attach = Attach::kConnect;
    /// Messages queued before `Receive` takes them (ZMQ_RCVHWM); past this, new ones are dropped.
    /// 0 means no limit.
    int receive_high_water_mark = 1000;
    /// Largest message accepted (ZMQ_MAXMSGSIZE), bytes; a peer that sends a larger one is
    /// disconnected. -1 means no limit.
    std::int64_t max_message_bytes = std::int64_t{64} << 20;
    /// How long closing waits (ZMQ_LINGER), milliseconds; -1 waits for ever.
    std::chrono::milliseconds linger{0};
    /// CURVE encryption and authentication (`curve.h`); unset, the socket is unencrypted.
    std::optional<CurveOptions> curve;

    /// Ok when every option is within its range; otherwise an error naming the option, its value
    /// and the rule it breaks. Does not read key files.
    Status Validate() const;
  };

  /// What `Receive` has seen since construction.
  struct Counters {
    /// Well-formed messages returned.
    std::uint64_t received = 0;
    /// Multipart messages with other than two parts, dropped.
    std::uint64_t malformed = 0;
    /// Messages whose topic starts with, but is not, a subscribed topic (ZeroMQ filters by
    /// prefix), dropped.
    std::uint64_t other_topic = 0;
    /// Connections to a publisher lost, for any reason: it closed or restarted, or libzmq closed
    /// the link on a protocol error, such as a message over `max_message_bytes`.
    std::uint64_t disconnects = 0;
    /// Disconnects after which libzmq would not have reconnected (a protocol error), so the
    /// subscriber (in the connect role) re-connected its endpoint itself.
    std::uint64_t reconnects = 0;
    /// ZeroMQ handshakes that failed: a peer that is not ZeroMQ, or disagrees on CURVE.
    std::uint64_t handshake_failures = 0;
  };

  /// Opens the socket on `endpoint` and subscribes to each of `topics`, matched exactly; the empty
  /// topic matches every topic. Throws `std::invalid_argument` when `options` are invalid or
  /// `topics` is empty, `KeyFileError` when a CURVE key file is bad, and `TransportError` when
  /// CURVE is unavailable or the endpoint cannot be bound or connected.
  Subscriber(zmq::context_t& context, const std::string& endpoint, std::vector<std::string> topics,
             const Options& options);
  /// As above, with default options.
  Subscriber(zmq::context_t& context, const std::string& endpoint, std::vector<std::string> topics);
  ~Subscriber();
  Subscriber(Subscriber&&) noexcept;
  /// Not assignable: the socket must outlive its monitor, and close before what authorises its
  /// clients.
  Subscriber& operator=(Subscriber&&) = delete;

  /// Waits up to `timeout` for the next well-formed message on a subscribed topic, skipping (and
  /// counting) malformed ones, and services the link monitor meanwhile. `std::nullopt` means
  /// nothing came in time. Throws `TransportError` when the socket fails, e.g. once its context is
  /// shut down. Precondition: `timeout >= 0` (`std::invalid_argument` otherwise).
  [[nodiscard]] std::optional<Received> Receive(std::chrono::milliseconds timeout);

  const Counters& counters() const { return counters_; }

  /// The endpoint in use, as for `Publisher::endpoint()`.
  const std::string& endpoint() const { return endpoint_; }

 private:
  // Takes one whole multipart message if one is waiting; true when one was taken.
  bool TakeWaiting(std::optional<Received>& out);
  bool Matches(std::string_view topic) const;

  // The socket closes after its monitor stops, and before its ZAP registration ends.
  std::unique_ptr<internal::ZapRegistration> zap_;
  zmq::socket_t socket_;
  std::unique_ptr<internal::LinkMonitor> monitor_;
  std::string endpoint_;
  std::vector<std::string> topics_;
  Counters counters_;
};

}  // namespace toch::transports
