#include "zap_handler.h"

#include <spdlog/spdlog.h>
#include <zmq.h>

#include <array>
#include <atomic>
#include <map>
#include <mutex>
#include <set>
#include <thread>
#include <utility>

#include "toch/transports/transport_error.h"

namespace toch::transports::internal {
namespace {

constexpr const char* kZapEndpoint = "inproc://zeromq.zap.01";
constexpr std::size_t kKeyBytes = 32;
// A ZAP request: version, request id, domain, address, routing id, mechanism, credentials.
constexpr std::size_t kRequestParts = 7;

std::atomic<std::uint64_t> g_next_id{0};

}  // namespace

class ZapHandler {
 public:
  explicit ZapHandler(zmq::context_t& context) {
    const std::string control_endpoint = "inproc://toch-zap-control-" + std::to_string(g_next_id++);
    try {
      requests_ = zmq::socket_t(context, zmq::socket_type::rep);
      requests_.set(zmq::sockopt::linger, 0);
      requests_.bind(kZapEndpoint);
      control_receiver_ = zmq::socket_t(context, zmq::socket_type::pair);
      control_receiver_.set(zmq::sockopt::linger, 0);
      control_receiver_.bind(control_endpoint);
      control_sender_ = zmq::socket_t(context, zmq::socket_type::pair);
      control_sender_.set(zmq::sockopt::linger, 0);
      control_sender_.connect(control_endpoint);
    } catch (const zmq::error_t& e) {
      std::string message = std::string(
                                "CURVE: cannot start the ZAP handler that checks "
                                "authorised client keys on ") +
                            kZapEndpoint + ": " + e.what();
      if (e.num() == EADDRINUSE) {
        message +=
            " (another ZAP handler is bound in this ZeroMQ context: use one mechanism to "
            "authorise clients, or a separate context)";
      }
      throw TransportError(message);
    }
    thread_ = std::thread([this] { Run(); });
  }

  ~ZapHandler() {
    try {
      static_cast<void>(control_sender_.send(zmq::str_buffer("stop"), zmq::send_flags::dontwait));
    } catch (const zmq::error_t&) {
      // The context is shut down: the thread sees that too and stops.
    }
    thread_.join();
  }

  void Add(const std::string& domain, std::set<std::string> keys, std::string source) {
    std::lock_guard<std::mutex> lock(mutex_);
    domains_[domain] = Domain{std::move(keys), std::move(source), 0};
  }

  void Remove(const std::string& domain) {
    std::lock_guard<std::mutex> lock(mutex_);
    domains_.erase(domain);
  }

 private:
  struct Domain {
    std::set<std::string> keys;  // binary, 32 bytes each
    std::string source;
    // Clients refused; logged at counts that are powers of two, so that one that keeps trying
    // cannot flood the log.
    std::uint64_t refused = 0;
  };

  void Run() {
    try {
      for (;;) {
        std::array<zmq::pollitem_t, 2> items{{{requests_.handle(), 0, ZMQ_POLLIN, 0},
                                              {control_receiver_.handle(), 0, ZMQ_POLLIN, 0}}};
        try {
          zmq::poll(items.data(), items.size(), std::chrono::milliseconds(-1));
        } catch (const zmq::error_t& e) {
          if (e.num() == EINTR) continue;
          throw;
        }
        if (items[1].revents & ZMQ_POLLIN) break;
        if (items[0].revents & ZMQ_POLLIN) Answer();
      }
      requests_.unbind(kZapEndpoint);
    } catch (const zmq::error_t& e) {
      if (e.num() != ETERM) spdlog::error("CURVE: the ZAP handler stopped: {}", e.what());
    }
    requests_.close();
    control_receiver_.close();
  }

  // Reads one request and sends its reply.
  void Answer() {
    std::vector<zmq::message_t> parts;
    do {
      parts.emplace_back();
      static_cast<void>(requests_.recv(parts.back(), zmq::recv_flags::none));
    } while (parts.back().more());
    const auto part = [&parts](std::size_t i) { return parts[i].to_string(); };
    std::string status = "400";
    std::string status_text = "malformed ZAP request";
    const std::string request_id = parts.size() > 1 ? part(1) : std::string();
    if (parts.size() == kRequestParts && part(0) == "1.0") {
      Decide(part(2), part(3), part(5), parts[6], status, status_text);
    }
    // The reply: version, request id, status code, status text, user id, metadata.
    const std::array<std::string, 6> reply{"1.0", request_id, status, status_text, "", ""};
    for (std::size_t i = 0; i < reply.size(); ++i) {
      const auto flags = i + 1 < reply.size() ? zmq::send_flags::sndmore : zmq::send_flags::none;
      static_cast<void>(requests_.send(zmq::buffer(reply[i]), flags));
    }
  }

  void Decide(const std::string& domain, const std::string& address, const std::string& mechanism,
              const zmq::message_t& credentials, std::string& status, std::string& status_text) {
    std::lock_guard<std::mutex> lock(mutex_);
    const auto found = domains_.find(domain);
    if (found == domains_.end()) {
      status = "200";
      status_text = "OK";
      return;
    }
    const std::string key = credentials.to_string();
    if (mechanism == "CURVE" && key.size() == kKeyBytes && found->second.keys.count(key) == 1) {
      status = "200";
      status_text = "OK";
      return;
    }
    status_text = "client key not authorised";
    const std::uint64_t refused = ++found->second.refused;
    if ((refused & (refused - 1)) != 0) return;
    std::array<char, 41> z85{};
    const bool encoded =
        mechanism == "CURVE" && key.size() == kKeyBytes &&
        zmq_z85_encode(z85.data(), reinterpret_cast<const std::uint8_t*>(key.data()), kKeyBytes) !=
            nullptr;
    spdlog::warn(
        "CURVE: refused a client from {} with public key {}: it is not among the authorised keys "
        "of {}{}. Fix: copy the client's NAME.key into that directory and restart, or give the "
        "client a key that is there",
        address, encoded ? z85.data() : ("(no CURVE key; mechanism " + mechanism + ")"),
        found->second.source,
        refused == 1 ? std::string() : " (" + std::to_string(refused) + " refusals so far)");
  }

  zmq::socket_t requests_;
  zmq::socket_t control_receiver_;
  zmq::socket_t control_sender_;
  std::mutex mutex_;
  std::map<std::string, Domain> domains_;
  std::thread thread_;
};

namespace {

// The running handler of each context, by its handle. The mutex also covers the start and stop of
// a handler, so that a new one binds only once the old one has unbound.
std::mutex g_registry_mutex;
std::map<void*, std::weak_ptr<ZapHandler>> g_registry;

std::shared_ptr<ZapHandler> HandlerFor(zmq::context_t& context) {
  std::lock_guard<std::mutex> lock(g_registry_mutex);
  std::weak_ptr<ZapHandler>& entry = g_registry[context.handle()];
  if (std::shared_ptr<ZapHandler> running = entry.lock()) return running;
  void* const handle = context.handle();
  std::shared_ptr<ZapHandler> started(new ZapHandler(context), [handle](ZapHandler* handler) {
    std::lock_guard<std::mutex> stop_lock(g_registry_mutex);
    delete handler;
    const auto it = g_registry.find(handle);
    if (it != g_registry.end() && it->second.expired()) g_registry.erase(it);
  });
  entry = started;
  return started;
}

}  // namespace

ZapRegistration::ZapRegistration(zmq::context_t& context,
                                 const std::vector<std::string>& authorized_keys,
                                 std::string keys_source)
    : handler_(HandlerFor(context)), domain_("toch-curve-" + std::to_string(g_next_id++)) {
  std::set<std::string> keys;
  for (const std::string& z85 : authorized_keys) {
    std::array<std::uint8_t, kKeyBytes> binary{};
    if (zmq_z85_decode(binary.data(), z85.c_str()) != nullptr) {
      keys.emplace(reinterpret_cast<const char*>(binary.data()), binary.size());
    }
  }
  handler_->Add(domain_, std::move(keys), std::move(keys_source));
}

ZapRegistration::~ZapRegistration() { handler_->Remove(domain_); }

}  // namespace toch::transports::internal
