#pragma once

#include <CLI/CLI.hpp>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>
#include <zmq.hpp>

#include "markerfill/common/expected.hpp"
#include "markerfill/protocol/latency_histogram.hpp"

namespace markerfill::clients {

// SIGINT / SIGTERM set a flag (without SA_RESTART, so blocking ZeroMQ calls return EINTR)
// that the streaming commands poll to finish cleanly.
void install_interrupt_handlers();
[[nodiscard]] bool interrupted();

// Wall clock, ns since the Unix epoch: the protocol's *_time_ns fields.
[[nodiscard]] std::int64_t unix_time_ns();

// A valid protocol stream name from a file name: the stem with every character outside
// [A-Za-z0-9_.-] replaced by '_', cut to 64 bytes ("stream" if nothing is left).
[[nodiscard]] std::string stream_name_from_path(const std::filesystem::path& path);

// One [topic, payload] message as the daemon publishes it.
struct PublishedMessage {
  std::string topic;
  std::vector<std::byte> payload;
};

enum class ReceiveOutcome {
  message,      // `out` holds a two-part message
  malformed,    // a message arrived but was not two parts (its parts are discarded)
  timed_out,    // nothing arrived before the deadline
  interrupted,  // SIGINT / SIGTERM
};

// Waits for the next message on a SUB socket whose ZMQ_RCVTIMEO is short (the wait is sliced
// by it so interrupts are noticed). Past the deadline it returns timed_out even when messages
// keep arriving. No deadline waits until a message or an interrupt.
ReceiveOutcome receive_published(zmq::socket_t& socket,
                                 std::optional<std::chrono::steady_clock::time_point> deadline,
                                 PublishedMessage& out);

// Receive slice for ZMQ_RCVTIMEO on sockets used with receive_published.
inline constexpr int receive_slice_ms = 100;
inline constexpr int subscriber_reconnect_ms = 5;  // see open_subscriber

// CURVE client settings of a command that connects to markerfilld (both or neither).
struct CurveClientArgs {
  std::string server_public_file;  // --curve-server FILE.pub: the daemon's public key
  std::string secret_key_file;     // --curve-key FILE.key: ours (public key derived from it)
};

// Adds --curve-server and --curve-key to a subcommand.
void add_curve_options(CLI::App& command, CurveClientArgs& args);

// When a command's periodic status line is due: once per `period_s` of the steady clock, the
// first one period after construction; never when the period is not positive.
class StatusTicker {
 public:
  explicit StatusTicker(double period_s);
  [[nodiscard]] bool due(std::chrono::steady_clock::time_point now);

 private:
  std::chrono::steady_clock::duration period_;
  std::chrono::steady_clock::time_point next_;
};

// The CLI11 check of a --stream value (protocol::is_valid_stream_name), one wording for every
// command.
[[nodiscard]] CLI::Validator stream_name_check();

// Makes `socket` a CURVE client when args are set (before connect); an error line if the key
// files are unusable or only one of the two was given.
[[nodiscard]] Expected<void, Error> apply_curve_client(zmq::socket_t& socket,
                                                       const CurveClientArgs& args);

// How open_subscriber queues what arrives.
enum class SubscriberQueue {
  bounded,    // ZeroMQ's default receive high-water mark
  unbounded,  // queue here rather than lose at the daemon (a slow disk or terminal)
};

// A SUB socket for receive_published: the receive slice, no linger, CURVE when `curve` is set,
// connected to `endpoint` and subscribed to every prefix of `subscriptions`. The error is one
// line: the CURVE key problem, or "cannot <action> '<endpoint>': <reason>".
[[nodiscard]] Expected<zmq::socket_t, Error> open_subscriber(
    zmq::context_t& context, const std::string& endpoint, const CurveClientArgs& curve,
    const std::vector<std::string>& subscriptions, SubscriberQueue queue,
    const std::string& action = "connect to");

// A PUSH socket to a daemon's input: at most `send_hwm` queued, nothing queued before the
// connection exists (so a send that times out means the daemon is not there or stopped
// reading), `linger_ms` for what is queued at close, sends waiting at most `send_timeout_ms`
// (-1: as long as it takes), CURVE when `curve` is set. The error is one line, as
// open_subscriber's.
[[nodiscard]] Expected<zmq::socket_t, Error> open_pusher(zmq::context_t& context,
                                                         const std::string& endpoint,
                                                         const CurveClientArgs& curve, int send_hwm,
                                                         int linger_ms, int send_timeout_ms = -1);

// What a client that heard nothing adds to its timeout line when it uses CURVE: a daemon that
// refuses our key (or whose key we have wrong) looks exactly like a silent one. "" without CURVE.
[[nodiscard]] std::string curve_silence_hint(const CurveClientArgs& args);

// A daemon session change seen by one subscriber (the daemon restarted, or another daemon took
// its ports): its model and sequence numbers started over.
struct SessionChange {
  std::uint64_t from_session = 0;
  std::uint64_t to_session = 0;
  std::uint64_t first_sequence = 0;  // of the new session: frames 0 .. first - 1 never arrived
  std::optional<std::int64_t> last_source_frame;   // producer frame of the last one received
  std::optional<std::int64_t> first_source_frame;  // and of the first one of the new session
  std::uint64_t lost = 0;                          // what the change cost (see observe)
};

// Frames lost on the way to one subscriber, from the daemon's output sequence numbers (one
// counter per topic: live and smoothed frames of a stream each count 0, 1, 2, …). The first
// frame seen starts the count (frames before a late join are not losses). A new session
// (daemon restart) is a loss: the new session's first sequence, or the producer's source
// frames skipped across the change when that is more (the old session's unpublished tail).
class SequenceTracker {
 public:
  // Returns the frames skipped before this one (0 when it is the expected next frame).
  std::uint64_t observe(std::uint64_t session_id, std::uint64_t sequence,
                        std::optional<std::int64_t> source_frame = std::nullopt);
  // Frames up to and including `last_sequence` that never arrived (end of stream known from a
  // status after its EndOfStream was lost); counted once.
  std::uint64_t missing_through(std::uint64_t last_sequence);
  [[nodiscard]] std::uint64_t lost() const { return lost_; }
  [[nodiscard]] std::optional<std::uint64_t> next() const { return next_; }
  [[nodiscard]] const std::vector<SessionChange>& session_changes() const {
    return session_changes_;
  }

 private:
  std::optional<std::uint64_t> session_;
  std::optional<std::uint64_t> next_;
  std::optional<std::int64_t> last_source_frame_;
  std::uint64_t lost_ = 0;
  std::vector<SessionChange> session_changes_;
};

// "daemon session changed 2 times (a1b2… → c3d4… at source frame 812, 40 frames lost; …)",
// "" when there was none.
[[nodiscard]] std::string describe_session_changes(const std::vector<SessionChange>& changes);

// "p50 0.412 ms, p99 0.930 ms, p99.9 1.204 ms, max 2.311 ms (n frames)" or "no samples".
[[nodiscard]] std::string describe_latency(const protocol::LatencyHistogram& latency);

}  // namespace markerfill::clients
