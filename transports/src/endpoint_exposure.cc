#include "toch/transports/endpoint_exposure.h"

#include <arpa/inet.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <string>

namespace toch::transports {
namespace {

bool IsLocalhost(std::string_view host) {
  constexpr std::string_view kLocalhost = "localhost";
  if (host.size() != kLocalhost.size()) return false;
  for (std::size_t i = 0; i < host.size(); ++i) {
    if (std::tolower(static_cast<unsigned char>(host[i])) != kLocalhost[i]) return false;
  }
  return true;
}

bool IsLoopbackHost(std::string_view host) {
  if (IsLocalhost(host)) return true;
  const std::string text(host);
  std::array<unsigned char, 16> address{};
  if (inet_pton(AF_INET, text.c_str(), address.data()) == 1) return address[0] == 127;
  if (inet_pton(AF_INET6, text.c_str(), address.data()) == 1) {
    const bool leading_zeros =
        std::all_of(address.begin(), address.begin() + 10, [](unsigned char b) { return b == 0; });
    if (leading_zeros && address[10] == 0 && address[11] == 0 &&
        std::all_of(address.begin() + 12, address.end() - 1,
                    [](unsigned char b) { return b == 0; })) {
      return address[15] == 1;  // ::1
    }
    // An IPv4-mapped address, ::ffff:a.b.c.d.
    return leading_zeros && address[10] == 0xFF && address[11] == 0xFF && address[12] == 127;
  }
  return false;
}

}  // namespace

bool ReachesBeyondLoopback(std::string_view endpoint) {
  const std::size_t scheme_end = endpoint.find("://");
  if (scheme_end == std::string_view::npos) return true;
  const std::string_view scheme = endpoint.substr(0, scheme_end);
  if (scheme == "inproc" || scheme == "ipc") return false;
  if (scheme != "tcp") return true;
  std::string_view address = endpoint.substr(scheme_end + 3);
  if (const std::size_t source_end = address.find(';'); source_end != std::string_view::npos) {
    address = address.substr(source_end + 1);
  }
  std::string_view host;
  if (!address.empty() && address.front() == '[') {
    const std::size_t close = address.find(']');
    if (close == std::string_view::npos) return true;
    host = address.substr(1, close - 1);
  } else {
    const std::size_t port_start = address.rfind(':');
    if (port_start == std::string_view::npos) return true;
    host = address.substr(0, port_start);
  }
  return !IsLoopbackHost(host);
}

}  // namespace toch::transports
