#pragma once

#include <atomic>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <cstdint>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "markerfill/bridges/qtm_protocol.hpp"
#include "markerfill/common/expected.hpp"

namespace markerfill::clients {

// One frame as QTM clients get it, in the label order of the parameters it was made under.
struct QtmFrame {
  std::uint32_t frame_number = 0;
  std::uint64_t timestamp_us = 0;
  std::vector<float> xyz_mm;       // NaN = missing
  std::vector<float> residual_mm;  // one per marker
};

struct QtmServerOptions {
  std::string axis_upwards = "+Z";
  std::size_t queue_frames = 240;  // per client, before new frames are dropped for it
  std::size_t max_clients = 32;
};

// Counters, readable from any thread.
struct QtmServerCounters {
  std::atomic<std::uint64_t> clients_accepted{0};
  std::atomic<std::uint64_t> clients_refused{0};
  std::atomic<std::uint64_t> clients_now{0};
  std::atomic<std::uint64_t> frames_sent{0};     // data packets queued to clients
  std::atomic<std::uint64_t> frames_dropped{0};  // not queued: that client's queue was full
  std::atomic<std::uint64_t> commands{0};
  std::atomic<std::uint64_t> commands_refused{0};  // answered with an error packet
  std::atomic<std::uint64_t> malformed{0};         // connections closed on a malformed packet
  std::atomic<std::uint64_t> clients_stalled{0};   // closed: replies piled up unread
};

// A Qualisys RT protocol server (TCP, little-endian) on its own I/O thread. The publish_*
// calls may come from any one thread; made on the I/O thread itself (a handler of io_context())
// they take effect at once, with no hand-off. Each client has its own bounded queue, so a slow
// client loses frames (counted) without delaying the others.
class QtmServer {
 public:
  explicit QtmServer(QtmServerOptions options);
  ~QtmServer();
  QtmServer(const QtmServer&) = delete;
  QtmServer& operator=(const QtmServer&) = delete;

  Expected<void, Error> start(const std::string& address, std::uint16_t port);
  [[nodiscard]] std::uint16_t port() const { return port_; }
  // The I/O thread's context, for sources that feed the server from that thread.
  [[nodiscard]] boost::asio::io_context& io_context() { return io_; }

  // New parameters (labels, frequency): a change tells clients capture stopped and started.
  void publish_parameters(std::vector<std::string> labels, double frequency_hz);
  void publish_frame(std::shared_ptr<const QtmFrame> frame);
  void publish_end();  // the stream ended: clients get a capture-stopped event
  // Tells clients QTM is shutting down, flushes for up to a second, joins the I/O thread.
  void stop();

  [[nodiscard]] const QtmServerCounters& counters() const { return counters_; }

  class Session;
  struct State;

 private:
  void accept_next();

  QtmServerOptions options_;
  boost::asio::io_context io_;
  boost::asio::ip::tcp::acceptor acceptor_;
  std::shared_ptr<State> state_;  // touched on the I/O thread only
  QtmServerCounters counters_;
  std::uint16_t port_ = 0;
  std::thread thread_;
  bool stopped_ = false;
};

}  // namespace markerfill::clients
