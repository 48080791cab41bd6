#pragma once

// The ZAP handler (ZeroMQ RFC 27) that enforces CURVE servers' authorised client keys.
//
// libzmq asks the REP socket bound at `inproc://zeromq.zap.01` of a context whether to admit each
// client that completes a CURVE handshake with a server socket of that context. A context has at
// most one such handler; it runs a thread that answers the requests.
//
// Each server socket with an authorised-keys list takes a `ZapRegistration` before it binds or
// connects, and sets the registration's domain as its ZMQ_ZAP_DOMAIN. The first registration of a
// context starts the handler, the last one to be destroyed stops it (its thread is joined, the
// endpoint unbound). A socket must be closed before its registration is destroyed: a CURVE server
// whose context has no handler admits every client. Requests from other domains (CURVE servers
// without a list) are admitted, as they would be without a handler.

#include <memory>
#include <string>
#include <vector>
#include <zmq.hpp>

namespace toch::transports::internal {

class ZapHandler;

class ZapRegistration {
 public:
  // Admits, on the returned domain, exactly the clients whose Z85 public key is in
  // `authorized_keys`. `owner` and `keys_source` name the socket and the key directory in logs.
  // Throws `TransportError` when the handler cannot be started, e.g. because another ZAP handler
  // is bound in `context`.
  ZapRegistration(zmq::context_t& context, const std::vector<std::string>& authorized_keys,
                  std::string keys_source);
  ~ZapRegistration();
  ZapRegistration(const ZapRegistration&) = delete;
  ZapRegistration& operator=(const ZapRegistration&) = delete;

  const std::string& domain() const { return domain_; }

 private:
  std::shared_ptr<ZapHandler> handler_;
  std::string domain_;
};

}  // namespace toch::transports::internal
