#pragma once

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>
#include <zmq.hpp>

#include "markerfill/protocol/metadata.hpp"
#include "stream_support.hpp"

namespace markerfill::clients {

// The daemon's output as seen by a producer: a SUB socket on <stream>/status, <stream>/eos and
// $daemon/status, so `replay` can notice that the daemon refused its stream (a Status whose
// details carry "rejected") and that its end-of-stream went out.
class DaemonWatch {
 public:
  // endpoint "" = no watch (every query answers "nothing seen"). `input_endpoint` is where we
  // send: a daemon whose $daemon/status names another input port is not ours and is ignored.
  DaemonWatch(zmq::context_t& context, const std::string& endpoint, const std::string& stream,
              const std::string& input_endpoint, const CurveClientArgs& curve);

  [[nodiscard]] const std::optional<std::string>& setup_error() const { return setup_error_; }
  // Waits (bounded) for the daemon's answer to our $daemon/status subscription: afterwards
  // our subscriptions are in place. False: nothing there (the watch stays passive).
  bool wait_connected(std::chrono::milliseconds timeout);
  [[nodiscard]] bool connected() const { return connected_; }
  // Takes every message already queued, without blocking.
  void poll();
  // Receives until our end-of-stream or a rejection arrives, or the timeout.
  void wait_for_end(std::chrono::milliseconds timeout);
  [[nodiscard]] const std::optional<std::string>& rejection() const { return rejection_; }
  // Set with rejection() when the daemon refused frames we sent (not our metadata): how many
  // it had refused when it told us, and the peer it saw them from.
  struct FrameRejection {
    std::uint64_t count = 0;
    std::string peer;
    std::string message_type;
  };
  [[nodiscard]] const std::optional<FrameRejection>& frame_rejection() const {
    return frame_rejection_;
  }
  // Our frames refused as unknown_stream: the daemon has lost our Metadata (it restarted, or
  // released the stream after an idle spell); not fatal, the Metadata is sent again
  // (take_metadata_request), but the frames are gone.
  [[nodiscard]] const std::optional<FrameRejection>& unknown_stream_rejection() const {
    return unknown_stream_rejection_;
  }
  // True once after each unknown_stream rejection of ours.
  bool take_metadata_request() { return std::exchange(metadata_requested_, false); }
  // A frame we sent: a frame rejection notice names its last frame (sequence and capture
  // time), and only one that names ours is ours (another producer's frames on our stream name
  // are its own business).
  void note_sent(std::uint64_t sequence, std::int64_t capture_time_ns);
  // The Metadata we send: a metadata rejection notice that names other metadata (another
  // producer's on our stream name) is not ours.
  void note_metadata(const protocol::MetadataMessage& metadata);
  // Our EndOfStream went out: a rejected EndOfStream on our stream is ours from now on.
  void note_end_sent() { end_sent_ = true; }
  [[nodiscard]] bool end_seen() const { return end_seen_; }
  // Daemon sessions seen after the first (each a restart of the daemon we feed: what it had
  // of our stream, its model and unpublished frames, is gone).
  [[nodiscard]] std::uint64_t session_changes() const { return session_changes_; }
  [[nodiscard]] std::optional<std::uint64_t> first_session() const { return first_session_; }
  [[nodiscard]] std::optional<std::uint64_t> session() const { return session_; }

 private:
  void take(const PublishedMessage& message);

  std::optional<zmq::socket_t> socket_;
  std::string stream_;
  std::string input_port_;  // ":PORT" of the endpoint we send to ("" = not checked)
  std::optional<std::string> setup_error_;
  std::optional<std::string> rejection_;
  std::optional<FrameRejection> frame_rejection_;
  std::optional<FrameRejection> unknown_stream_rejection_;
  bool metadata_requested_ = false;
  // (sequence, capture time) of the latest frames sent, by sequence modulo its size.
  std::vector<std::pair<std::uint64_t, std::int64_t>> sent_;
  struct SentMetadata {
    std::uint64_t version = 0;
    std::uint64_t markers = 0;
    double rate_hz = 0.0;
    std::string source;
  };
  std::optional<SentMetadata> metadata_;
  bool end_sent_ = false;
  bool connected_ = false;
  bool end_seen_ = false;
  bool foreign_ = false;  // the endpoint is another daemon's output
  std::optional<std::uint64_t> first_session_;
  std::optional<std::uint64_t> session_;
  std::uint64_t session_changes_ = 0;
};

// The daemon's default output endpoint next to an input endpoint: tcp://HOST:PORT+1 (the
// daemon's 5555 / 5556 layout), "" when `input` is not tcp with a numeric port.
[[nodiscard]] std::string default_output_endpoint(const std::string& input);

}  // namespace markerfill::clients
