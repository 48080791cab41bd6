#include "toch/transports/zmq_endpoints.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <climits>
#include <utility>

#include "link_monitor.h"
#include "toch/transports/endpoint_exposure.h"
#include "zap_handler.h"

namespace toch::transports {
namespace {

Status ValidateLinger(const std::string& owner, std::chrono::milliseconds linger) {
  if (linger.count() < -1 || linger.count() > INT_MAX) {
    return ViolatedConstraint(owner + "::Options::linger", linger.count(),
                              "-1 <= linger <= " + std::to_string(INT_MAX) + " ms");
  }
  return Status::Ok();
}

// Binds or connects `socket`, and returns the endpoint as ZeroMQ resolved it. Warns when an
// unencrypted socket binds an endpoint that other hosts can reach.
std::string AttachSocket(zmq::socket_t& socket, Attach attach, const std::string& endpoint,
                         std::string_view owner, bool encrypted) {
  std::string resolved;
  try {
    if (attach == Attach::kBind) {
      socket.bind(endpoint);
      resolved = socket.get(zmq::sockopt::last_endpoint);
    } else {
      socket.connect(endpoint);
      resolved = endpoint;
    }
  } catch (const zmq::error_t& e) {
    std::string message = std::string(owner) + ": cannot " +
                          (attach == Attach::kBind ? "bind" : "connect to") + " '" + endpoint +
                          "': " + e.what();
    if (e.num() == EADDRINUSE) {
      message +=
          " (another process is bound there, perhaps another toch refine: stop it, or choose "
          "another port)";
    } else if (e.num() == EINVAL || e.num() == EPROTONOSUPPORT) {
      message += " (an endpoint looks like tcp://127.0.0.1:5555, ipc:///tmp/toch or inproc://name)";
    }
    throw TransportError(message);
  }
  if (attach == Attach::kBind && !encrypted && ReachesBeyondLoopback(resolved)) {
    spdlog::warn(
        "{} binds '{}' without CURVE: other hosts can connect, read and send unencrypted "
        "messages. Fix: bind tcp://127.0.0.1:PORT to keep the stream on this machine, or enable "
        "CURVE (keys from `toch keygen`)",
        owner, resolved);
  }
  return resolved;
}

void ThrowIfInvalid(const Status& status) {
  if (!status.ok()) throw std::invalid_argument(status.message());
}

Status ValidateMaxMessageBytes(const std::string& owner, std::int64_t max_message_bytes) {
  if (max_message_bytes < -1 || max_message_bytes == 0) {
    return ViolatedConstraint(owner + "::Options::max_message_bytes", max_message_bytes,
                              "max_message_bytes > 0, or -1 for no limit");
  }
  return Status::Ok();
}

Status ValidateCurve(const std::string& owner, const std::optional<CurveOptions>& curve) {
  if (!curve) return Status::Ok();
  const Status status = curve->Validate();
  if (status.ok()) return status;
  return Status::Error(owner + "::Options::curve: " + status.message());
}

// Sets `socket` up as `curve` says, before it is attached; returns the registration with the ZAP
// handler that a server with authorised keys needs while the socket is open (null otherwise).
std::unique_ptr<internal::ZapRegistration> ApplyCurve(zmq::context_t& context,
                                                      zmq::socket_t& socket,
                                                      const CurveOptions& curve,
                                                      const std::string& owner,
                                                      const std::string& endpoint) {
  RequireCurve(owner + " on '" + endpoint + "' with Options::curve");
  const CurveKeyPair own = ReadCurveSecretKeyFile(curve.secret_key_file);
  try {
    if (curve.role == CurveRole::kClient) {
      socket.set(zmq::sockopt::curve_serverkey,
                 ReadCurvePublicKeyFile(curve.server_public_key_file));
      socket.set(zmq::sockopt::curve_publickey, own.public_key);
      socket.set(zmq::sockopt::curve_secretkey, own.secret_key);
      return nullptr;
    }
    socket.set(zmq::sockopt::curve_server, 1);
    socket.set(zmq::sockopt::curve_secretkey, own.secret_key);
    if (curve.authorized_keys_dir.empty()) return nullptr;
    auto registration = std::make_unique<internal::ZapRegistration>(
        context, ReadAuthorizedKeysDir(curve.authorized_keys_dir), curve.authorized_keys_dir);
    socket.set(zmq::sockopt::zap_domain, registration->domain());
    return registration;
  } catch (const zmq::error_t& e) {
    throw TransportError(owner + ": cannot set up CURVE for '" + endpoint + "': " + e.what());
  }
}

bool IsCurveServer(const std::optional<CurveOptions>& curve) {
  return curve && curve->role == CurveRole::kServer;
}

template <typename CountersT>
void AddLinkEvents(const internal::LinkEvents& events, CountersT& counters) {
  counters.disconnects += events.disconnects;
  counters.reconnects += events.reconnects;
  counters.handshake_failures += events.handshake_failures;
}

}  // namespace

Status Publisher::Options::Validate() const {
  if (send_high_water_mark < 0) {
    return ViolatedConstraint("Publisher::Options::send_high_water_mark", send_high_water_mark,
                              "send_high_water_mark >= 0");
  }
  if (Status status = ValidateMaxMessageBytes("Publisher", max_message_bytes); !status.ok()) {
    return status;
  }
  if (Status status = ValidateCurve("Publisher", curve); !status.ok()) return status;
  return ValidateLinger("Publisher", linger);
}

Publisher::Publisher(zmq::context_t& context, const std::string& endpoint, const Options& options) {
  ThrowIfInvalid(options.Validate());
  try {
    socket_ = zmq::socket_t(context, zmq::socket_type::pub);
    socket_.set(zmq::sockopt::sndhwm, options.send_high_water_mark);
    socket_.set(zmq::sockopt::maxmsgsize, options.max_message_bytes);
    socket_.set(zmq::sockopt::linger, static_cast<int>(options.linger.count()));
    monitor_ = std::make_unique<internal::LinkMonitor>(context, socket_, options.attach,
                                                       "Publisher", options.max_message_bytes,
                                                       IsCurveServer(options.curve));
  } catch (const zmq::error_t& e) {
    throw TransportError("Publisher: cannot open a PUB socket for '" + endpoint + "': " + e.what());
  }
  if (options.curve) zap_ = ApplyCurve(context, socket_, *options.curve, "Publisher", endpoint);
  endpoint_ =
      AttachSocket(socket_, options.attach, endpoint, "Publisher", options.curve.has_value());
  monitor_->SetEndpoint(endpoint_);
}

Publisher::Publisher(zmq::context_t& context, const std::string& endpoint)
    : Publisher(context, endpoint, Options()) {}

Publisher::~Publisher() = default;
Publisher::Publisher(Publisher&&) noexcept = default;

void Publisher::Publish(std::string_view topic, std::string_view payload) {
  try {
    AddLinkEvents(monitor_->Service(socket_), counters_);
    // A PUB socket never blocks: past the high-water mark it drops, so both sends complete.
    static_cast<void>(socket_.send(zmq::buffer(topic), zmq::send_flags::sndmore));
    static_cast<void>(socket_.send(zmq::buffer(payload), zmq::send_flags::none));
  } catch (const zmq::error_t& e) {
    throw TransportError("Publisher on '" + endpoint_ + "': cannot send: " + e.what());
  }
}

Status Subscriber::Options::Validate() const {
  if (receive_high_water_mark < 0) {
    return ViolatedConstraint("Subscriber::Options::receive_high_water_mark",
                              receive_high_water_mark, "receive_high_water_mark >= 0");
  }
  if (Status status = ValidateMaxMessageBytes("Subscriber", max_message_bytes); !status.ok()) {
    return status;
  }
  if (Status status = ValidateCurve("Subscriber", curve); !status.ok()) return status;
  return ValidateLinger("Subscriber", linger);
}

Subscriber::Subscriber(zmq::context_t& context, const std::string& endpoint,
                       std::vector<std::string> topics, const Options& options)
    : topics_(std::move(topics)) {
  ThrowIfInvalid(options.Validate());
  if (topics_.empty()) {
    throw std::invalid_argument(
        "Subscriber: topics is empty. Violated constraint: at least one "
        "topic (the empty topic subscribes to all)");
  }
  try {
    socket_ = zmq::socket_t(context, zmq::socket_type::sub);
    socket_.set(zmq::sockopt::rcvhwm, options.receive_high_water_mark);
    socket_.set(zmq::sockopt::maxmsgsize, options.max_message_bytes);
    socket_.set(zmq::sockopt::linger, static_cast<int>(options.linger.count()));
    for (const std::string& topic : topics_) socket_.set(zmq::sockopt::subscribe, topic);
    monitor_ = std::make_unique<internal::LinkMonitor>(context, socket_, options.attach,
                                                       "Subscriber", options.max_message_bytes,
                                                       IsCurveServer(options.curve));
  } catch (const zmq::error_t& e) {
    throw TransportError("Subscriber: cannot open a SUB socket for '" + endpoint +
                         "': " + e.what());
  }
  if (options.curve) zap_ = ApplyCurve(context, socket_, *options.curve, "Subscriber", endpoint);
  endpoint_ =
      AttachSocket(socket_, options.attach, endpoint, "Subscriber", options.curve.has_value());
  monitor_->SetEndpoint(endpoint_);
}

Subscriber::Subscriber(zmq::context_t& context, const std::string& endpoint,
                       std::vector<std::string> topics)
    : Subscriber(context, endpoint, std::move(topics), Options()) {}

Subscriber::~Subscriber() = default;
Subscriber::Subscriber(Subscriber&&) noexcept = default;

bool Subscriber::Matches(std::string_view topic) const {
  return std::any_of(topics_.begin(), topics_.end(), [topic](const std::string& subscribed) {
    return subscribed.empty() || subscribed == topic;
  });
}

bool Subscriber::TakeWaiting(std::optional<Received>& out) {
  std::array<zmq::message_t, 2> parts;
  if (!socket_.recv(parts[0], zmq::recv_flags::dontwait)) return false;
  // The parts of a multipart message arrive together, so the rest is taken without waiting; parts
  // past the second are read only to be discarded.
  std::size_t num_parts = 1;
  zmq::message_t discarded;
  for (bool more = parts[0].more(); more; ++num_parts) {
    zmq::message_t& part = num_parts < parts.size() ? parts[num_parts] : discarded;
    static_cast<void>(socket_.recv(part, zmq::recv_flags::none));
    more = part.more();
  }
  if (num_parts != parts.size()) {
    ++counters_.malformed;
    return true;
  }
  std::string topic = parts[0].to_string();
  if (!Matches(topic)) {
    ++counters_.other_topic;
    return true;
  }
  ++counters_.received;
  out = Received{std::move(topic), parts[1].to_string()};
  return true;
}

std::optional<Received> Subscriber::Receive(std::chrono::milliseconds timeout) {
  if (timeout.count() < 0) {
    throw std::invalid_argument(
        "Subscriber::Receive: timeout = " + std::to_string(timeout.count()) +
        " ms. Violated constraint: timeout >= 0");
  }
  using Clock = std::chrono::steady_clock;
  const Clock::time_point deadline = Clock::now() + timeout;
  try {
    for (;;) {
      AddLinkEvents(monitor_->Service(socket_), counters_);
      std::optional<Received> received;
      const bool took = TakeWaiting(received);
      if (received) return received;
      const Clock::time_point now = Clock::now();
      auto remaining = std::chrono::ceil<std::chrono::milliseconds>(deadline - now);
      if (remaining.count() <= 0) return std::nullopt;
      if (took) continue;
      if (const std::optional<Clock::time_point> due = monitor_->due()) {
        remaining =
            std::min(remaining, std::max(std::chrono::ceil<std::chrono::milliseconds>(*due - now),
                                         std::chrono::milliseconds(0)));
      }
      std::array<zmq::pollitem_t, 2> items{
          {{socket_.handle(), 0, ZMQ_POLLIN, 0}, {monitor_->events().handle(), 0, ZMQ_POLLIN, 0}}};
      try {
        zmq::poll(items.data(), items.size(), remaining);
      } catch (const zmq::error_t& e) {
        if (e.num() != EINTR) throw;
      }
    }
  } catch (const zmq::error_t& e) {
    throw TransportError("Subscriber on '" + endpoint_ + "': cannot receive: " + e.what());
  }
}

}  // namespace toch::transports
