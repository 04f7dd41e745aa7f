#pragma once

#include <optional>
#include <string>

#include "markerfill/common/expected.hpp"

namespace markerfill::server {

// A ZeroMQ endpoint the daemon may bind: tcp://HOST:PORT (PORT 1..65535 or *), ipc://PATH or
// inproc://NAME.
struct Endpoint {
  std::string scheme;       // tcp, ipc or inproc
  std::string host;         // tcp: host name, IPv4, [IPv6] or * ; else the path / name
  std::optional<int> port;  // tcp with a numeric port
};

// The parsed endpoint, or one line saying what is wrong with it.
[[nodiscard]] Expected<Endpoint, Error> parse_endpoint(const std::string& text);

// True for endpoints that only this machine can reach: ipc, inproc, and tcp on 127.0.0.0/8,
// ::1 or localhost.
[[nodiscard]] bool is_local_only(const Endpoint& endpoint);

}  // namespace markerfill::server
