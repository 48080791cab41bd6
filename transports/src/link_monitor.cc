#include "link_monitor.h"

#include <spdlog/spdlog.h>
#include <zmq.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cstring>
#include <string>

namespace toch::transports::internal {
namespace {

// How long libzmq has to report that it retries a lost connection itself. It does so at once,
// from its I/O thread, so this is ample.
constexpr std::chrono::milliseconds kRetryGrace{100};
// The wait before a re-connect after a handshake that failed, doubled per failure up to the cap.
constexpr std::chrono::milliseconds kMinBackoff{100};
constexpr std::chrono::milliseconds kMaxBackoff{5000};
constexpr int kEvents = ZMQ_EVENT_CONNECTED | ZMQ_EVENT_CONNECT_RETRIED | ZMQ_EVENT_DISCONNECTED |
                        ZMQ_EVENT_HANDSHAKE_SUCCEEDED | ZMQ_EVENT_HANDSHAKE_FAILED_NO_DETAIL |
                        ZMQ_EVENT_HANDSHAKE_FAILED_PROTOCOL | ZMQ_EVENT_HANDSHAKE_FAILED_AUTH;

std::atomic<std::uint64_t> g_next_monitor{0};

// Whether the `count`th occurrence of an event is logged: the 1st, 2nd, 4th, 8th, ..., so that a
// peer that keeps failing cannot flood the log.
bool Logged(std::uint64_t count) { return count != 0 && (count & (count - 1)) == 0; }

std::string Occurrence(std::uint64_t count) {
  return count == 1 ? std::string() : " (" + std::to_string(count) + " times so far)";
}

}  // namespace

LinkMonitor::LinkMonitor(zmq::context_t& context, zmq::socket_t& socket, Attach attach,
                         std::string owner, std::int64_t max_message_bytes, bool curve_server)
    : monitored_(socket.handle()),
      attach_(attach),
      owner_(std::move(owner)),
      max_message_bytes_(max_message_bytes),
      curve_server_(curve_server),
      backoff_(kMinBackoff) {
  const std::string endpoint = "inproc://toch-link-monitor-" + std::to_string(g_next_monitor++);
  if (zmq_socket_monitor(socket.handle(), endpoint.c_str(), kEvents) != 0) throw zmq::error_t();
  events_ = zmq::socket_t(context, zmq::socket_type::pair);
  events_.set(zmq::sockopt::linger, 0);
  // No limit: past one, libzmq's I/O thread would block on the next event.
  events_.set(zmq::sockopt::rcvhwm, 0);
  events_.connect(endpoint);
}

LinkMonitor::~LinkMonitor() { zmq_socket_monitor(monitored_, nullptr, 0); }

LinkEvents LinkMonitor::Service(zmq::socket_t& socket) {
  LinkEvents seen;
  for (;;) {
    // An event is two parts: 6 bytes (the event, 16 bits, and its value, 32 bits), then the
    // endpoint.
    zmq::message_t header;
    if (!events_.recv(header, zmq::recv_flags::dontwait)) break;
    zmq::message_t address;
    if (header.more()) static_cast<void>(events_.recv(address, zmq::recv_flags::none));
    if (header.size() != 6) continue;
    std::uint16_t event = 0;
    std::uint32_t value = 0;
    std::memcpy(&event, header.data(), sizeof event);
    std::memcpy(&value, static_cast<const char*>(header.data()) + sizeof event, sizeof value);
    OnEvent(event, value, seen);
  }
  if (due_ && Clock::now() >= *due_) {
    due_.reset();
    ++seen.reconnects;
    ++total_.reconnects;
    if (Logged(total_.reconnects)) {
      if (handshake_failed_) {
        spdlog::info(
            "{} on '{}': re-connecting after the failed handshake, which ZeroMQ does not "
            "retry by itself{}",
            owner_, endpoint_, Occurrence(total_.reconnects));
      } else {
        spdlog::warn(
            "{} on '{}': the connection was closed on a protocol error, after which ZeroMQ does "
            "not reconnect: the peer sent a message over max_message_bytes ({}) or a malformed "
            "one. Re-connecting{}. Fix: raise max_message_bytes if such messages are legitimate, "
            "or find out why the peer sends them",
            owner_, endpoint_,
            max_message_bytes_ < 0 ? std::string("no limit")
                                   : std::to_string(max_message_bytes_) + " bytes",
            Occurrence(total_.reconnects));
      }
    }
    try {
      socket.disconnect(endpoint_);
    } catch (const zmq::error_t& e) {
      if (e.num() != ENOENT) throw;
    }
    socket.connect(endpoint_);
    backoff_ = std::min(backoff_ * 2, kMaxBackoff);
  }
  return seen;
}

void LinkMonitor::OnEvent(std::uint16_t event, std::uint32_t value, LinkEvents& seen) {
  switch (event) {
    case ZMQ_EVENT_DISCONNECTED:
      ++seen.disconnects;
      ++total_.disconnects;
      if (attach_ == Attach::kConnect) {
        due_ = Clock::now() + std::max(kRetryGrace, backoff_);
      } else if (Logged(total_.disconnects)) {
        spdlog::info("{} on '{}': a peer disconnected{}", owner_, endpoint_,
                     Occurrence(total_.disconnects));
      }
      return;
    case ZMQ_EVENT_CONNECT_RETRIED:
    case ZMQ_EVENT_CONNECTED:
      if (due_) {
        // libzmq reconnects by itself: the peer closed or restarted.
        due_.reset();
        if (Logged(total_.disconnects)) {
          spdlog::info("{} on '{}': the connection was lost; ZeroMQ is reconnecting{}", owner_,
                       endpoint_, Occurrence(total_.disconnects));
        }
      }
      return;
    case ZMQ_EVENT_HANDSHAKE_SUCCEEDED:
      handshake_failed_ = false;
      backoff_ = kMinBackoff;
      return;
    case ZMQ_EVENT_HANDSHAKE_FAILED_NO_DETAIL:
    case ZMQ_EVENT_HANDSHAKE_FAILED_PROTOCOL:
    case ZMQ_EVENT_HANDSHAKE_FAILED_AUTH:
      break;
    default:
      return;
  }
  handshake_failed_ = true;
  ++seen.handshake_failures;
  ++total_.handshake_failures;
  if (!Logged(total_.handshake_failures)) return;
  if (event == ZMQ_EVENT_HANDSHAKE_FAILED_AUTH && curve_server_) {
    // The ZAP handler has logged the client's key.
    spdlog::info("{} on '{}': refused a client whose key is not authorised{}", owner_, endpoint_,
                 Occurrence(total_.handshake_failures));
  } else if (event == ZMQ_EVENT_HANDSHAKE_FAILED_AUTH) {
    spdlog::warn(
        "{} on '{}': the CURVE server refused this socket's key (ZAP status {}){}. Fix: add this "
        "socket's public key file (NAME.key) to the server's authorised keys directory",
        owner_, endpoint_, value, Occurrence(total_.handshake_failures));
  } else {
    spdlog::warn(
        "{} on '{}': a ZeroMQ handshake failed ({}){}. Fix: check that the peer is a ZeroMQ "
        "endpoint, that both sides use CURVE or neither does, and that the client holds the "
        "server's public key",
        owner_, endpoint_,
        event == ZMQ_EVENT_HANDSHAKE_FAILED_NO_DETAIL ? zmq_strerror(static_cast<int>(value))
                                                      : "protocol error",
        Occurrence(total_.handshake_failures));
  }
}

}  // namespace toch::transports::internal
