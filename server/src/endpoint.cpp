#include "markerfill/server/endpoint.hpp"

#include <charconv>

namespace markerfill::server {

Expected<Endpoint, Error> parse_endpoint(const std::string& text) {
  const std::size_t separator = text.find("://");
  if (separator == std::string::npos) {
    return Error{"endpoint '" + text + "': expected tcp://HOST:PORT, ipc://PATH or inproc://NAME"};
  }
  Endpoint endpoint;
  endpoint.scheme = text.substr(0, separator);
  const std::string rest = text.substr(separator + 3);
  if (endpoint.scheme == "ipc" || endpoint.scheme == "inproc") {
    if (rest.empty()) return Error{"endpoint '" + text + "': empty " + endpoint.scheme + " name"};
    endpoint.host = rest;
    return endpoint;
  }
  if (endpoint.scheme != "tcp") {
    return Error{"endpoint '" + text + "': unsupported scheme '" + endpoint.scheme +
                 "' (tcp, ipc or inproc)"};
  }
  const std::size_t colon = rest.rfind(':');
  if (colon == std::string::npos) return Error{"endpoint '" + text + "': missing :PORT"};
  endpoint.host = rest.substr(0, colon);
  const std::string port = rest.substr(colon + 1);
  if (endpoint.host.empty()) return Error{"endpoint '" + text + "': missing host"};
  if (endpoint.host.front() == '[' && endpoint.host.back() != ']') {
    return Error{"endpoint '" + text + "': unterminated [IPv6] host"};
  }
  for (char c : endpoint.host) {
    const bool ok = (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') ||
                    c == '.' || c == '-' || c == '_' || c == ':' || c == '[' || c == ']' ||
                    c == '*' || c == ';' || c == '%';
    if (!ok) return Error{"endpoint '" + text + "': bad character in host"};
  }
  if (port == "*") return endpoint;
  int value = 0;
  const char* const end = port.data() + port.size();
  const std::from_chars_result parsed = std::from_chars(port.data(), end, value);
  if (port.empty() || parsed.ec != std::errc{} || parsed.ptr != end || value < 1 || value > 65535) {
    return Error{"endpoint '" + text + "': port must be 1..65535 or *, not '" + port + "'"};
  }
  endpoint.port = value;
  return endpoint;
}

bool is_local_only(const Endpoint& endpoint) {
  if (endpoint.scheme != "tcp") return true;
  // "eth0;127.0.0.1" style source;destination forms are not loopback-only.
  const std::string& host = endpoint.host;
  if (host == "localhost" || host == "[::1]" || host == "::1") return true;
  if (!host.starts_with("127.")) return false;
  for (char c : host) {
    if (!((c >= '0' && c <= '9') || c == '.')) return false;
  }
  return true;
}

}  // namespace markerfill::server
