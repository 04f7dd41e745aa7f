#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>
#include <zmq.hpp>

#include "markerfill/engine/streaming_filler.hpp"
#include "markerfill/engine/types.hpp"
#include "markerfill/protocol/codec.hpp"
#include "markerfill/server/config.hpp"
#include "markerfill/server/daemon.hpp"

namespace markerfill::server::test {

// A bundled recording in millimetres, as a producer would send it.
struct Recording {
  std::vector<std::string> names;
  double rate_hz = 0.0;
  std::int64_t first_frame = 1;
  engine::FrameMatrix frames_mm;  // NaN = missing
};

// Reads tests/data/<file>; fails the calling test (ADD_FAILURE) and returns nullopt on error.
std::optional<Recording> load_recording(const std::string& file, std::ptrdiff_t max_frames = -1);

// A config for in-process daemons on ephemeral loopback ports, unlimited output buffering.
Config loopback_config();

// A Daemon bound and running on its own thread; stopped and joined on destruction.
class DaemonThread {
 public:
  explicit DaemonThread(Config config);
  ~DaemonThread();
  DaemonThread(const DaemonThread&) = delete;
  DaemonThread& operator=(const DaemonThread&) = delete;

  [[nodiscard]] bool ok() const { return ok_; }
  [[nodiscard]] const std::string& input() const { return daemon_.input_endpoint(); }
  [[nodiscard]] const std::string& output() const { return daemon_.output_endpoint(); }
  // Stops and joins; afterwards the daemon's counters may be read.
  void stop();
  [[nodiscard]] const Daemon& daemon() const { return daemon_; }

 private:
  Daemon daemon_;
  bool ok_ = false;
  std::thread thread_;
};

struct Received {
  std::string topic;
  protocol::Message message;
};

// A SUB socket with bounded receives.
class Subscriber {
 public:
  Subscriber(zmq::context_t& context, const std::string& endpoint,
             const std::vector<std::string>& prefixes);
  // Waits (bounded) until the daemon has seen our subscriptions: it answers the
  // $daemon/status subscription at once, and a connection's subscriptions arrive in order.
  [[nodiscard]] bool wait_until_connected(std::chrono::milliseconds timeout);
  [[nodiscard]] std::optional<Received> receive(std::chrono::milliseconds timeout);

 private:
  zmq::socket_t socket_;
};

// A PUSH socket that speaks the protocol.
class Producer {
 public:
  Producer(zmq::context_t& context, const std::string& endpoint);
  void send_bytes(const std::vector<std::byte>& bytes);
  void send(const protocol::Message& message);
  void send_metadata(const std::string& stream, const Recording& recording,
                     std::uint32_t version = 1);
  // Row `t` of the recording as frame `sequence`.
  void send_frame(const std::string& stream, const Recording& recording, std::ptrdiff_t t,
                  std::uint64_t sequence, std::uint32_t metadata_version = 1);
  void send_end(const std::string& stream, std::uint64_t frame_count, std::int64_t last_source);

 private:
  zmq::socket_t socket_;
};

protocol::FrameMessage input_frame(const std::string& stream, const Recording& recording,
                                   std::ptrdiff_t t, std::uint64_t sequence,
                                   std::uint32_t metadata_version = 1);

// StreamingFiller run directly on the given frames (the daemon's reference computation).
struct ReferenceRun {
  std::vector<engine::StreamFrame> live;      // by index
  std::vector<engine::StreamFrame> smoothed;  // by index
};
ReferenceRun run_reference(const engine::FrameMatrix& frames_mm,
                           const engine::StreamingOptions& options);

// Everything a subscriber saw of one stream, in arrival order.
struct Collected {
  std::vector<protocol::FrameMessage> live;
  std::vector<protocol::FrameMessage> smoothed;
  std::vector<protocol::MetadataMessage> metadata;
  std::vector<protocol::StatusMessage> status;
  std::optional<protocol::EndOfStreamMessage> eos;
  bool frame_before_metadata = false;  // a frame arrived before any metadata of its version
};

// The reference settings for what the daemon did: `options` unchanged when the last status of
// the stream reports no late swap (the frame-count schedule of `fill --lag` was kept), else
// with the model schedule that status reported as forced_schedule (which reproduces the run).
// `late_swaps` (optional) receives the count.
engine::StreamingOptions as_served(engine::StreamingOptions options, const Collected& got,
                                   std::int64_t* late_swaps = nullptr);

// Receives until `stream`'s end of stream (or the timeouts); returns what arrived for it.
Collected collect_until_eos(Subscriber& subscriber, const std::string& stream,
                            std::chrono::milliseconds per_message, std::chrono::seconds total);

// Compares published frames with reference StreamFrames: sequence = index, positions to
// tol_mm (NaN where NaN), states, sd; `rejected[t]` lists the input_rejected markers of frame t.
void expect_frames_match(const std::vector<protocol::FrameMessage>& published,
                         const std::vector<engine::StreamFrame>& reference, bool smoothed,
                         double tol_mm,
                         const std::vector<std::vector<std::uint32_t>>& rejected = {});

protocol::MarkerState expected_state(engine::SampleState state, bool smoothed);

}  // namespace markerfill::server::test
