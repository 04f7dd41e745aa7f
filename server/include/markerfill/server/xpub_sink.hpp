#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "markerfill/common/expected.hpp"
#include "markerfill/server/output_sink.hpp"

namespace markerfill::server {

struct XpubSinkCounters {
  std::uint64_t published = 0;        // [topic, payload] messages handed to the socket
  std::uint64_t refused = 0;          // not sent: socket error (never a full pipe, see below)
  std::uint64_t subscriptions = 0;    // subscribe messages seen
  std::uint64_t unsubscriptions = 0;  // unsubscribe messages seen (a subscriber left)
};

// The daemon's XPUB output in drop mode: each subscriber has its own pipe of at most
// `high_water_mark` messages. A subscriber that keeps up never reaches it; one that stalls
// loses the messages beyond it (seen as gaps in the frames' sequence numbers), and nobody
// else is affected. ZeroMQ does not report which pipe dropped, so losses are counted by the
// subscribers, not here.
class XpubSink final : public OutputSink {
 public:
  XpubSink(zmq::context_t& context, int high_water_mark);

  // Binds (tcp://127.0.0.1:* picks a free port); an error line on failure.
  [[nodiscard]] Expected<void, Error> bind(const std::string& endpoint);

  bool publish(std::string_view topic, std::span<const std::byte> payload) override;
  [[nodiscard]] zmq::socket_t* poll_socket() override { return &socket_; }
  void on_readable(const SubscribeHandler& subscribed) override;
  [[nodiscard]] const std::string& endpoint() const override { return endpoint_; }
  [[nodiscard]] nlohmann::json status() const override;
  void close() override;

  [[nodiscard]] const XpubSinkCounters& counters() const { return counters_; }
  [[nodiscard]] int high_water_mark() const { return high_water_mark_; }

 private:
  zmq::socket_t socket_;
  int high_water_mark_;
  std::string endpoint_;
  XpubSinkCounters counters_;
};

}  // namespace markerfill::server
