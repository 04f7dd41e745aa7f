#pragma once

#include <cstdint>
#include <map>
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
  std::uint64_t published_bytes = 0;  // payload + topic bytes handed to the socket
  std::uint64_t subscribers_cut = 0;  // disconnected by the output-queue budget
};

// The daemon's XPUB output in drop mode: each subscriber has its own pipe of at most
// `high_water_mark` messages. A subscriber that keeps up never reaches it; one that stalls
// loses the messages beyond it (seen as gaps in the frames' sequence numbers), and nobody
// else is affected. ZeroMQ does not report which pipe dropped, so losses are counted by the
// subscribers, not here.
//
// Output-queue budget: ZeroMQ neither reports a pipe's size nor drops one subscriber, so the
// sink follows each subscriber's TCP connection (a socket monitor gives its descriptor): one
// whose kernel send queue is non-empty and has not moved since the last check is stalled, and
// everything published since it stalled is counted as held in its pipe (an upper bound: it may
// not subscribe to all of it), at most high_water_mark × the largest message. When the total
// exceeds the budget, the stalled subscriber holding the most is disconnected (shutdown of its
// connection: ZeroMQ frees its pipe; a SUB reconnects by itself and starts afresh).
class XpubSink final : public OutputSink {
 public:
  // `queue_budget_bytes` 0: no total cap.
  XpubSink(zmq::context_t& context, int high_water_mark, std::int64_t queue_budget_bytes = 0);
  ~XpubSink() override;
  XpubSink(const XpubSink&) = delete;
  XpubSink& operator=(const XpubSink&) = delete;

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
  // Follows the connections and enforces the output-queue budget (called periodically).
  void check_queues();

 private:
  struct Peer {
    std::string address;                 // far end, "host:port"
    int outq_bytes = -1;                 // kernel send queue at the last check
    std::uint64_t stalled_at_bytes = 0;  // published_bytes when it was first seen stalled
    bool stalled = false;
  };
  void read_monitor();
  [[nodiscard]] std::uint64_t held_bytes(const Peer& peer) const;

  zmq::socket_t socket_;
  int high_water_mark_;
  std::int64_t queue_budget_bytes_;
  std::optional<zmq::socket_t> monitor_;  // PAIR end of the XPUB's socket monitor
  std::map<int, Peer> peers_;             // by connection descriptor
  std::size_t largest_message_bytes_ = 0;
  std::uint64_t held_estimate_bytes_ = 0;
  std::string endpoint_;
  XpubSinkCounters counters_;
};

}  // namespace markerfill::server
