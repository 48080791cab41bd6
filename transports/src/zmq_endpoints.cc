#include "toch/transports/zmq_endpoints.h"

#include <algorithm>
#include <array>
#include <cerrno>
#include <climits>
#include <utility>

#include "link_monitor.h"

namespace toch::transports {
namespace {

Status Violated(const std::string& option, long long value, const std::string& constraint) {
  return Status::Error(option + " = " + std::to_string(value) +
                       ". Violated constraint: " + constraint);
}

Status ValidateLinger(const std::string& owner, std::chrono::milliseconds linger) {
  if (linger.count() < -1 || linger.count() > INT_MAX) {
    return Violated(owner + "::Options::linger", linger.count(),
                    "-1 <= linger <= " + std::to_string(INT_MAX) + " ms");
  }
  return Status::Ok();
}

// Binds or connects `socket`, and returns the endpoint as ZeroMQ resolved it.
std::string AttachSocket(zmq::socket_t& socket, Attach attach, const std::string& endpoint,
                         std::string_view owner) {
  try {
    if (attach == Attach::kBind) {
      socket.bind(endpoint);
      return socket.get(zmq::sockopt::last_endpoint);
    }
    socket.connect(endpoint);
    return endpoint;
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
}

void ThrowIfInvalid(const Status& status) {
  if (!status.ok()) throw std::invalid_argument(status.message());
}

Status ValidateMaxMessageBytes(const std::string& owner, std::int64_t max_message_bytes) {
  if (max_message_bytes < -1 || max_message_bytes == 0) {
    return Violated(owner + "::Options::max_message_bytes", max_message_bytes,
                    "max_message_bytes > 0, or -1 for no limit");
  }
  return Status::Ok();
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
    return Violated("Publisher::Options::send_high_water_mark", send_high_water_mark,
                    "send_high_water_mark >= 0");
  }
  if (Status status = ValidateMaxMessageBytes("Publisher", max_message_bytes); !status.ok()) {
    return status;
  }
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
                                                       /*curve_server=*/false);
  } catch (const zmq::error_t& e) {
    throw TransportError("Publisher: cannot open a PUB socket for '" + endpoint + "': " + e.what());
  }
  endpoint_ = AttachSocket(socket_, options.attach, endpoint, "Publisher");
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
    return Violated("Subscriber::Options::receive_high_water_mark", receive_high_water_mark,
                    "receive_high_water_mark >= 0");
  }
  if (Status status = ValidateMaxMessageBytes("Subscriber", max_message_bytes); !status.ok()) {
    return status;
  }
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
                                                       /*curve_server=*/false);
  } catch (const zmq::error_t& e) {
    throw TransportError("Subscriber: cannot open a SUB socket for '" + endpoint +
                         "': " + e.what());
  }
  endpoint_ = AttachSocket(socket_, options.attach, endpoint, "Subscriber");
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
