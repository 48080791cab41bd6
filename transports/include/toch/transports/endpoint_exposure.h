#pragma once

/// Whether a ZeroMQ endpoint reaches beyond this machine's loopback interface.
///
/// An endpoint that does lets other hosts read what a publisher sends or feed a subscriber, so the
/// endpoints warn when they bind one without CURVE (`curve.h`). The classification reads the
/// endpoint's text only; it resolves no name and opens nothing.
///
/// Loopback-only (false):
/// - `inproc://...` and `ipc://...`;
/// - `tcp://` to an IPv4 address in 127.0.0.0/8, to `[::1]`, to `[::ffff:127.x.y.z]`, or to the
///   host name `localhost` (any case).
///
/// Beyond loopback (true):
/// - `tcp://*:...`, `tcp://0.0.0.0:...` and `tcp://[::]:...` (every interface);
/// - `tcp://` to any other address, host name or interface name;
/// - every other transport (`pgm`, `epgm`, `udp`, `ws`, ...), and text that is not an endpoint.
///
/// For a connecting `tcp://source;host:port` endpoint, the host after the `;` decides.

#include <string_view>

namespace toch::transports {

/// True when `endpoint` binds or connects beyond loopback, as listed above. Never throws.
bool ReachesBeyondLoopback(std::string_view endpoint);

}  // namespace toch::transports
