#include "tcp_listen.hpp"

#include <boost/system/error_code.hpp>

namespace markerfill::clients {

Expected<void, Error> listen_tcp(boost::asio::ip::tcp::acceptor& acceptor,
                                 const std::string& address, std::uint16_t port) {
  namespace asio = boost::asio;
  boost::system::error_code error;
  const asio::ip::address ip = asio::ip::make_address(address, error);
  if (error) return Error{"'" + address + "' is not an IP address"};
  const asio::ip::tcp::endpoint endpoint(ip, port);
  acceptor.open(endpoint.protocol(), error);
  if (!error) acceptor.set_option(asio::socket_base::reuse_address(true), error);
  if (!error) acceptor.bind(endpoint, error);
  if (!error) acceptor.listen(asio::socket_base::max_listen_connections, error);
  if (error) {
    return Error{"cannot listen on " + address + ":" + std::to_string(port) + ": " +
                 error.message()};
  }
  return {};
}

}  // namespace markerfill::clients
