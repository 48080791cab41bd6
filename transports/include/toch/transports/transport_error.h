#pragma once

/// The error that `toch::transports` throws when a socket, or what it needs to open one (a key
/// file, a ZeroMQ feature), cannot be set up or used.

#include <stdexcept>

namespace toch::transports {

/// A socket that could not be set up or used. The message names the endpoint or file, ZeroMQ's
/// reason where there is one, and what to do about it.
class TransportError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace toch::transports
