#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "markerfill/engine/streaming_filler.hpp"
#include "markerfill/protocol/end_of_stream.hpp"
#include "markerfill/protocol/errors.hpp"
#include "markerfill/protocol/frame.hpp"
#include "markerfill/protocol/latency_histogram.hpp"
#include "markerfill/protocol/metadata.hpp"
#include "markerfill/protocol/status.hpp"
#include "markerfill/protocol/topic.hpp"
#include "markerfill/server/clock.hpp"
#include "markerfill/server/config.hpp"
#include "markerfill/server/counter_map.hpp"
#include "markerfill/server/input_plausibility.hpp"
#include "markerfill/server/publisher.hpp"
#include "markerfill/server/sequence_tracker.hpp"

namespace markerfill::server {

struct StreamCounters {
  std::uint64_t frames_in = 0;        // frame messages that decoded, accepted or not
  std::uint64_t frames_accepted = 0;  // pushed into the filler
  std::uint64_t live_out = 0;         // published on <stream>/live
  std::uint64_t smoothed_out = 0;     // published on <stream>/smoothed
  std::uint64_t live_dropped = 0;     // not published: encoding failed or the publisher refused
  std::uint64_t smoothed_dropped = 0;
  std::uint64_t other_dropped = 0;  // meta / status / eos not published
  std::uint64_t metadata_in = 0;
  std::uint64_t end_of_streams = 0;
  std::uint64_t marker_set_changes = 0;  // a new marker set started a new model
  std::uint64_t idle_flushes = 0;
  std::uint64_t sequence_gaps = 0;           // a jump forward in the producer's sequence
  std::uint64_t frames_lost = 0;             // frames skipped by those jumps
  std::uint64_t duplicates = 0;              // a sequence seen already: dropped
  std::uint64_t reordered = 0;               // late within the reorder window: dropped
  std::uint64_t source_restarts = 0;         // back to 0 or out-of-window jump: accepted
  std::uint64_t late = 0;                    // behind the reorder window: dropped
  std::uint64_t stale_metadata_version = 0;  // frame names another metadata_version: accepted
  CounterMap malformed;         // DecodeError names, for messages whose header named us
  CounterMap rejected_frames;   // frames not pushed, by reason
  CounterMap rejected_samples;  // marker samples turned input_rejected, by reason
};

// One stream: its StreamingFiller (one model per marker set), counters, and the mapping of filler
// output to published Frame / Metadata / EndOfStream / Status messages. Not thread-safe: the
// daemon's socket thread owns it; only model refits run elsewhere (through the RefitLauncher).
class StreamProcessor {
 public:
  StreamProcessor(std::string stream, std::uint64_t session_id, const Config& config,
                  Publisher& publisher, engine::RefitLauncher launcher = {});
  ~StreamProcessor();
  StreamProcessor(const StreamProcessor&) = delete;
  StreamProcessor& operator=(const StreamProcessor&) = delete;

  // Producer metadata. A changed marker set (or rate) flushes the current model's window and
  // starts a new model and output metadata version. `prebuilt`: the new model's filler, built
  // elsewhere for this metadata (see needs_new_filler); null builds it here.
  void on_metadata(const protocol::MetadataMessage& metadata,
                   std::unique_ptr<engine::StreamingFiller> prebuilt = nullptr);
  // True when on_metadata(metadata) would build a new filler (a new stream, a new run after
  // an end of stream, another marker set or rate).
  [[nodiscard]] bool needs_new_filler(const protocol::MetadataMessage& metadata) const;
  // Where fillers the stream is done with go (destroyed there); unset: destroyed in place.
  void set_retire(std::function<void(std::unique_ptr<engine::StreamingFiller>)> retire) {
    retire_ = std::move(retire);
  }
  // A decoded producer frame (normalised in place); publishes one live frame and every
  // smoothed frame that became final.
  void on_frame(protocol::FrameMessage& frame, Timestamp received);
  // Flushes the window, publishes the last smoothed frames, then the EndOfStream and a status.
  void on_end_of_stream(const protocol::EndOfStreamMessage& eos);
  void on_malformed(protocol::DecodeError error);
  // Publishes the pending smoothed frames when no frame arrived for idle_timeout_ms
  // (`now_steady_ns` from steady_time_ns()).
  void on_tick(std::int64_t now_steady_ns);
  // Publishes every pending smoothed frame (smoothed with the data there is).
  void flush();
  // The idle timeout counts from now: input held while the stream was built is not old.
  void mark_active(std::int64_t now_steady_ns) { last_frame_steady_ns_ = now_steady_ns; }

  void publish_metadata();
  void publish_status(std::int64_t now_ns);

  [[nodiscard]] const std::string& stream() const { return stream_; }
  [[nodiscard]] bool has_metadata() const { return metadata_.has_value(); }
  [[nodiscard]] const StreamCounters& counters() const { return counters_; }
  [[nodiscard]] std::size_t pending_smoothed() const { return pending_.size(); }
  // The metadata as published (session, output version, model), std::nullopt before any.
  [[nodiscard]] std::optional<protocol::MetadataMessage> output_metadata() const;
  [[nodiscard]] protocol::StatusMessage status(std::int64_t now_ns) const;
  [[nodiscard]] nlohmann::json details() const;
  // Receive → publish on the socket thread, steady clock.
  [[nodiscard]] const protocol::LatencyHistogram& live_latency() const { return live_latency_; }
  [[nodiscard]] const protocol::LatencyHistogram& smoothed_latency() const {
    return smoothed_latency_;
  }

 private:
  // What the publisher needs of an input frame until its smoothed output is out.
  struct FrameInfo {
    std::int64_t index = 0;      // filler index
    std::uint64_t sequence = 0;  // our output sequence
    std::int64_t source_frame = 0;
    std::int64_t capture_time_ns = 0;
    std::int64_t receive_time_ns = 0;    // wall clock, for the wire
    std::int64_t receive_steady_ns = 0;  // steady clock, for the latency
    std::vector<std::uint32_t> rejected_markers;
    std::vector<std::uint32_t> source_filled_markers;  // published as source_filled
  };

  void start_epoch(std::unique_ptr<engine::StreamingFiller> prebuilt = nullptr);
  void drop_filler();
  bool check_sequence(std::uint64_t sequence);
  void reject_frame(const std::string& reason);
  void publish_frame(const engine::StreamFrame& out, const FrameInfo& info, bool smoothed);
  void publish_smoothed(std::vector<engine::StreamFrame>& smoothed);
  std::uint32_t output_version_for(std::uint32_t model_version) const;
  void ensure_metadata_published(std::uint32_t output_version);
  bool send(protocol::TopicKind kind);

  std::string stream_;
  std::array<std::string, 5> topics_;  // by TopicKind: live, smoothed, meta, status, eos
  std::uint64_t session_id_;
  const Config& config_;
  Publisher& publisher_;
  engine::RefitLauncher launcher_;
  std::function<void(std::unique_ptr<engine::StreamingFiller>)> retire_;

  std::optional<protocol::MetadataMessage> metadata_;  // the producer's latest
  std::unique_ptr<engine::StreamingFiller> filler_;
  // Output metadata_version = epoch_base_ + model version (0 while warming up), so every
  // model and every marker set has its own metadata version.
  std::uint32_t epoch_base_ = 0;
  std::uint32_t model_version_ = 0;  // newest model version seen in this epoch
  std::int64_t model_rank_ = 0;      // of the newest model (kept after end of stream)
  std::uint32_t refits_ = 0;
  std::size_t schedule_sent_ = 0;        // model schedule entries of this model a status carried
  std::uint32_t published_version_ = 0;  // newest metadata_version published (0 = none)
  bool epoch_open_ = false;

  SequenceTracker sequence_tracker_;  // the producer's sequence numbers (policy in its header)
  SequenceVerdict last_sequence_verdict_ = SequenceVerdict::first;
  InputPlausibility plausibility_;  // zero positions and jumps (policy in its header)
  std::uint64_t output_sequence_ = 0;
  std::uint64_t run_frames_published_ = 0;  // frames published since the last EndOfStream
  // Set by an end of stream until the next epoch: its frame count and the output sequence of
  // its last frame, repeated in every status so a subscriber that lost the EndOfStream
  // message still learns where the stream ended.
  std::optional<std::uint64_t> ended_frame_count_;
  std::optional<std::uint64_t> ended_last_sequence_;
  std::deque<FrameInfo> pending_;  // accepted frames whose smoothed output is not out yet
  std::int64_t last_frame_steady_ns_ = 0;

  engine::Vector input_mm_;
  std::vector<engine::StreamFrame> smoothed_;
  protocol::FrameMessage out_frame_;
  std::vector<std::byte> buffer_;
  std::vector<std::uint32_t> rejected_scratch_;

  StreamCounters counters_;
  protocol::LatencyHistogram receipt_age_;  // producer capture → our receipt (input backlog)
  protocol::LatencyHistogram live_latency_;
  protocol::LatencyHistogram smoothed_latency_;
};

}  // namespace markerfill::server
