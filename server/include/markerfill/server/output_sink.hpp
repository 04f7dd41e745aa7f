#pragma once

#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <zmq.hpp>

#include "markerfill/server/publisher.hpp"

namespace markerfill::server {

// One output of the daemon (the XPUB topics today; a recorder endpoint or a web viewer
// later). The daemon attaches sinks to its fan-out, polls their sockets on the socket thread
// and lists their status under "outputs" of $daemon/status; it knows nothing else about them.
class OutputSink : public Publisher {
 public:
  // Called for every subscription prefix a new subscriber asks for, so the daemon can send
  // it the metadata (and daemon status) it needs at once.
  using SubscribeHandler = std::function<void(std::string_view prefix)>;

  // The socket to poll for ZMQ_POLLIN, or nullptr when the sink needs no polling.
  [[nodiscard]] virtual zmq::socket_t* poll_socket() { return nullptr; }
  // Handles what arrived on poll_socket() (bounded work per call).
  virtual void on_readable(const SubscribeHandler& /*subscribed*/) {}
  [[nodiscard]] virtual const std::string& endpoint() const = 0;
  [[nodiscard]] virtual nlohmann::json status() const = 0;
  // Closes the socket (after the final messages); the daemon calls it once, at shutdown.
  virtual void close() {}
};

}  // namespace markerfill::server
