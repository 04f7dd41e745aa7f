#pragma once

#include <boost/asio/ip/tcp.hpp>
#include <cstdint>
#include <string>

#include "markerfill/common/expected.hpp"

namespace markerfill::clients {

// Opens, binds (address reuse on) and listens on `address`:`port` (0: any free port). The error
// is one line: "'<address>' is not an IP address" or "cannot listen on <address>:<port>: …".
[[nodiscard]] Expected<void, Error> listen_tcp(boost::asio::ip::tcp::acceptor& acceptor,
                                               const std::string& address, std::uint16_t port);

}  // namespace markerfill::clients
