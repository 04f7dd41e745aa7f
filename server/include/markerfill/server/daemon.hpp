#pragma once

#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <zmq.hpp>

#include "markerfill/protocol/frame.hpp"
#include "markerfill/server/admission_control.hpp"
#include "markerfill/server/config.hpp"
#include "markerfill/server/counter_map.hpp"
#include "markerfill/server/curve_server.hpp"
#include "markerfill/server/log_limiter.hpp"
#include "markerfill/server/publisher.hpp"
#include "markerfill/server/stream_processor.hpp"

namespace markerfill::server {

struct DaemonCounters {
  std::uint64_t messages_in = 0;
  std::uint64_t controls = 0;
  std::uint64_t subscriptions = 0;      // subscribe messages seen on the XPUB socket
  std::uint64_t published = 0;          // [topic, payload] messages sent
  std::uint64_t dropped = 0;            // not sent: output high-water mark
  CounterMap malformed;                 // every undecodable input message, by DecodeError
  CounterMap rejected;                  // decodable but not acceptable, by reason
};

// markerfilld: a PULL input socket and an XPUB output socket, one StreamProcessor per stream,
// asio signals and timers; everything on the thread that calls run().
class Daemon final : public Publisher {
 public:
  explicit Daemon(Config config);
  ~Daemon() override;
  Daemon(const Daemon&) = delete;
  Daemon& operator=(const Daemon&) = delete;

  // Binds both endpoints (tcp://127.0.0.1:* picks a free port); an error line on failure.
  [[nodiscard]] std::optional<std::string> bind();
  // The endpoints actually bound (ZMQ_LAST_ENDPOINT), valid after bind().
  [[nodiscard]] const std::string& input_endpoint() const { return input_endpoint_; }
  [[nodiscard]] const std::string& output_endpoint() const { return output_endpoint_; }
  [[nodiscard]] std::uint64_t session_id() const { return session_id_; }
  [[nodiscard]] const DaemonCounters& counters() const { return counters_; }
  [[nodiscard]] const std::map<std::string, std::unique_ptr<StreamProcessor>, std::less<>>& streams()
      const {
    return streams_;
  }

  // Runs until request_stop() or SIGINT/SIGTERM, then flushes every stream, publishes the
  // final status and returns the exit code (0; 1 after a fatal socket error). Precondition:
  // bind() succeeded.
  int run();
  // Thread-safe; run() returns within one poll period (≤ 50 ms) plus the final flush.
  void request_stop() { stop_requested_.store(true); }

  bool publish(std::string_view topic, std::span<const std::byte> payload) override;

 private:
  void handle_input(const zmq::message_t& message, std::int64_t receive_time_ns);
  void handle_subscription(const zmq::message_t& message);
  void handle_control(std::string_view stream, const zmq::message_t& message);
  void count_malformed(protocol::DecodeError error, std::string_view stream);
  void count_rejected(const std::string& reason, std::string_view stream);
  StreamProcessor* find_stream(std::string_view stream);
  void publish_daemon_status(std::int64_t now_ns, std::string_view message);
  void log_status() const;
  void shutdown();

  Config config_;
  std::uint64_t session_id_;
  zmq::context_t context_;
  zmq::socket_t input_;
  zmq::socket_t output_;
  CurveServer curve_;           // stopped before context_ closes (shutdown)
  AdmissionControl admission_;  // stream owners, budgets, idle release
  std::string input_endpoint_;
  std::string output_endpoint_;
  std::atomic<bool> stop_requested_{false};
  std::int64_t started_ns_ = 0;

  std::map<std::string, std::unique_ptr<StreamProcessor>, std::less<>> streams_;
  protocol::FrameMessage input_frame_;
  std::vector<std::byte> buffer_;
  DaemonCounters counters_;
  LogLimiter log_limiter_;
};

// markerfilld's main(): parse the command line, validate, bind, run.
int daemon_main(int argc, const char* const* argv);

}  // namespace markerfill::server
