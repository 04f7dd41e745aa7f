#pragma once

#include <atomic>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>
#include <zmq.hpp>

#include "markerfill/common/expected.hpp"
#include "markerfill/protocol/dispatch.hpp"
#include "markerfill/protocol/frame.hpp"
#include "markerfill/server/admission_control.hpp"
#include "markerfill/server/clock.hpp"
#include "markerfill/server/config.hpp"
#include "markerfill/server/counter_map.hpp"
#include "markerfill/server/curve_server.hpp"
#include "markerfill/server/fit_launcher.hpp"
#include "markerfill/server/frame_rejection_notices.hpp"
#include "markerfill/server/log_limiter.hpp"
#include "markerfill/server/output_sink.hpp"
#include "markerfill/server/publisher.hpp"
#include "markerfill/server/stream_builder.hpp"
#include "markerfill/server/stream_processor.hpp"
#include "markerfill/server/xpub_sink.hpp"

namespace markerfill::server {

// Stream openings: each metadata that needs a new filler (a new stream, a new run after an
// end of stream, another marker set) is built off the socket thread (StreamBuilder).
struct OpeningCounters {
  std::uint64_t requested = 0;     // openings admitted and sent to the builder
  std::uint64_t built = 0;         // ready, the stream's queued input processed
  std::uint64_t failed = 0;        // the build failed (stream_build_failed)
  std::uint64_t rate_limited = 0;  // refused: the peer opened too many too fast
  std::uint64_t queued = 0;        // input messages held while their stream was being built
  std::uint64_t queue_full = 0;    // refused: the opening's queue was full
  std::int64_t max_build_ns = 0;   // longest build
  std::int64_t max_wait_ns = 0;    // longest metadata receipt → stream ready
};

struct DaemonCounters {
  std::uint64_t messages_in = 0;
  std::uint64_t controls = 0;
  OpeningCounters openings;
  CounterMap malformed;  // every undecodable input message, by DecodeError
  CounterMap rejected;   // decodable but not acceptable, by reason
  // Input messages read since the input socket was last found empty: how far behind the input
  // the daemon is, in messages (ZeroMQ does not tell its queue length); its largest value
  // since the last periodic status.
  std::uint64_t input_queue_depth = 0;
  std::uint64_t input_queue_max_depth = 0;
};

// markerfilld: a PULL input socket, one StreamProcessor per stream, output sinks (the XPUB
// topics by default; more may be attached), asio signals and timers; everything on the
// thread that calls run(). Model refits run on worker threads (the RefitLauncher), new
// streams' fillers are built on the StreamBuilder's thread.
class Daemon final : private protocol::MessageHandler {
 public:
  explicit Daemon(Config config);
  ~Daemon() override;
  Daemon(const Daemon&) = delete;
  Daemon& operator=(const Daemon&) = delete;

  // Binds the input and the XPUB output (tcp://127.0.0.1:* picks a free port); an error line
  // on failure.
  [[nodiscard]] Expected<void, Error> bind();
  // Adds another output before run(): it gets every published message and is polled when it
  // has a socket. Its status appears under "outputs" of $daemon/status.
  void attach(std::unique_ptr<OutputSink> sink);
  // The endpoints actually bound (ZMQ_LAST_ENDPOINT), valid after bind().
  [[nodiscard]] const std::string& input_endpoint() const { return input_endpoint_; }
  [[nodiscard]] const std::string& output_endpoint() const { return xpub_->endpoint(); }
  [[nodiscard]] std::uint64_t session_id() const { return session_id_; }
  [[nodiscard]] const DaemonCounters& counters() const { return counters_; }
  [[nodiscard]] const XpubSink& xpub() const { return *xpub_; }
  [[nodiscard]] zmq::context_t& context() { return context_; }
  [[nodiscard]] const std::map<std::string, std::unique_ptr<StreamProcessor>, std::less<>>&
  streams() const {
    return streams_;
  }

  // Runs until request_stop() or SIGINT/SIGTERM, then flushes every stream, publishes the
  // final status and returns the exit code (0; 1 after a fatal socket error). Precondition:
  // bind() succeeded.
  int run();
  // Thread-safe; run() returns within one poll period (≤ 50 ms) plus the final flush.
  void request_stop() { stop_requested_.store(true); }

 private:
  // protocol::MessageHandler, for input messages.
  bool wants(const protocol::MessageHeader& header) override;
  void on_frame(const protocol::MessageHeader& header, protocol::FrameMessage& frame) override;
  void on_metadata(const protocol::MessageHeader& header,
                   protocol::MetadataMessage& metadata) override;
  void on_end_of_stream(const protocol::MessageHeader& header,
                        protocol::EndOfStreamMessage& eos) override;
  void on_control(const protocol::MessageHeader& header,
                  protocol::ControlMessage& control) override;
  void on_malformed(const protocol::MessageHeader* header, protocol::DecodeError error) override;

  // A stream being opened: its metadata and what arrived for it since, in order.
  struct QueuedInput {
    zmq::message_t message;  // shares the received message (and its peer metadata)
    Timestamp received;
  };
  struct Opening {
    std::uint64_t id = 0;
    protocol::MetadataMessage metadata;
    std::deque<QueuedInput> queue;
    std::size_t queued_bytes = 0;
    std::int64_t started_steady_ns = 0;
  };

  void handle_input(const zmq::message_t& message);
  // Dispatches one input message received at `received`; an exception is counted, not thrown.
  void dispatch_input(const zmq::message_t& message, Timestamp received);
  void start_opening(std::string_view stream, const protocol::MetadataMessage& metadata);
  void queue_for_opening(Opening& opening, std::string_view stream);
  // Installs every filler the builder finished and processes what was queued for its stream.
  void collect_built();
  void handle_subscription(std::string_view prefix);
  void count_malformed(protocol::DecodeError error, std::string_view stream);
  void count_rejected(const std::string& reason, std::string_view stream);
  // A Frame / EndOfStream refused: counted, and told to the producer on <stream>/status.
  void reject_input(const std::string& reason, const protocol::MessageHeader& header);
  StreamProcessor* find_stream(std::string_view stream);
  void publish_daemon_status(std::int64_t now_ns, std::string_view message);
  void log_status() const;
  // Receives and handles at most `max_messages` queued input messages (fewer once a stop is
  // requested, with `until_stop`); returns how many.
  int receive_input(int max_messages, bool until_stop);
  // At shutdown: cancels the fits and processes the input already queued (bounded in time).
  void drain_input();
  void shutdown(bool fatal);

  Config config_;
  std::uint64_t session_id_;
  zmq::context_t context_;
  zmq::socket_t input_;
  CurveServer curve_;           // stopped before context_ closes (shutdown)
  AdmissionControl admission_;  // stream owners, budgets, idle release
  std::string input_endpoint_;
  XpubSink* xpub_ = nullptr;  // owned by sinks_
  std::vector<std::unique_ptr<OutputSink>> sinks_;
  FanoutPublisher fanout_;
  FrameRejectionNotices frame_notices_{fanout_, session_id_};
  std::atomic<bool> stop_requested_{false};
  std::int64_t started_ns_ = 0;
  std::int64_t started_steady_ns_ = 0;
  Timestamp received_;  // of the input message being dispatched

  FitLauncher fits_;       // before the fillers, whose launchers refer to it
  StreamBuilder builder_;  // before streams_: their fillers are retired to it
  std::map<std::string, Opening, std::less<>> openings_;
  std::uint64_t next_opening_id_ = 1;
  std::map<std::string, std::unique_ptr<StreamProcessor>, std::less<>> streams_;
  // Streams whose end of stream arrived (steady ns of its receipt); erased after
  // stream_release_ms or when a new stream needs the room.
  std::map<std::string, std::int64_t, std::less<>> ended_streams_;
  const zmq::message_t* current_message_ = nullptr;  // the input message being dispatched
  protocol::FrameMessage input_frame_;
  std::vector<std::byte> buffer_;
  DaemonCounters counters_;
  LogLimiter log_limiter_;
};

// markerfilld's main(): parse the command line, validate, bind, run.
int daemon_main(int argc, const char* const* argv);

}  // namespace markerfill::server
