#include "view_subscriber.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <span>
#include <utility>
#include <vector>
#include <zmq.hpp>

#include "markerfill/protocol/end_of_stream.hpp"
#include "markerfill/protocol/frame.hpp"
#include "markerfill/protocol/metadata.hpp"
#include "markerfill/protocol/status.hpp"
#include "stream_support.hpp"
#include "view_runs.hpp"
#include "view_wire.hpp"

namespace markerfill::clients {

namespace {

using Clock = std::chrono::steady_clock;

// Receive slice: bounds how late the newest frame is handed over when the stream pauses.
constexpr int view_receive_slice_ms = 5;
// Without --stream, another stream is followed once the current one sent nothing this long.
constexpr auto stream_switch_after = std::chrono::seconds(1);
constexpr auto viewer_status_period = std::chrono::milliseconds(500);
// Metadata versions remembered per stream (the daemon bumps the version with every model).
constexpr std::size_t remembered_versions = 256;

// Whether the model was in use for each Metadata version of one stream's session.
struct ModelReadiness {
  std::uint64_t session_id = 0;
  std::map<std::uint32_t, bool> ready_by_version;
};

nlohmann::json metadata_json(const protocol::MetadataMessage& meta, std::uint32_t run) {
  return {{"type", "meta"},
          {"run", run},
          {"stream", meta.stream},
          {"session_id", std::to_string(meta.session_id)},
          {"metadata_version", meta.metadata_version},
          {"marker_names", meta.marker_names},
          {"rate_hz", meta.rate_hz},
          {"source", meta.source},
          {"model",
           {{"state", protocol::to_string(meta.model_state)}, {"version", meta.model_version}}}};
}

}  // namespace

ViewSubscriber::ViewSubscriber(ViewServer& server, Options options)
    : server_(server), options_(std::move(options)) {}

int ViewSubscriber::run() {
  const char* const me = "markerfill view";
  zmq::context_t context(1);
  zmq::socket_t socket(context, zmq::socket_type::sub);
  socket.set(zmq::sockopt::reconnect_ivl, subscriber_reconnect_ms);
  socket.set(zmq::sockopt::rcvtimeo, view_receive_slice_ms);
  socket.set(zmq::sockopt::linger, 0);
  if (const auto error = apply_curve_client(socket, options_.curve); !error) {
    std::fprintf(stderr, "%s: %s\n", me, error.error().message.c_str());
    return 2;
  }
  try {
    socket.connect(options_.endpoint);
  } catch (const zmq::error_t& e) {
    std::fprintf(stderr, "%s: cannot connect to '%s': %s\n", me, options_.endpoint.c_str(),
                 e.what());
    return 2;
  }
  if (options_.stream.empty()) {
    socket.set(zmq::sockopt::subscribe, "");
  } else {
    for (protocol::TopicKind kind : {options_.topic, protocol::TopicKind::meta,
                                     protocol::TopicKind::status, protocol::TopicKind::eos}) {
      socket.set(zmq::sockopt::subscribe, protocol::topic(options_.stream, kind));
    }
    socket.set(zmq::sockopt::subscribe, std::string(protocol::daemon_status_topic));
  }
  const bool want_smoothed = options_.topic == protocol::TopicKind::smoothed;
  const auto display_period = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(1.0 / options_.max_display_hz));

  std::string followed = options_.stream;
  Clock::time_point followed_last_frame{};
  std::vector<std::byte> pending;  // newest undisplayed frame payload of `followed`
  bool have_pending = false;
  std::int64_t pending_receive_ns = 0;
  std::uint32_t skipped = 0;
  Clock::time_point last_display{};
  Clock::time_point last_viewer_status{};

  long messages = 0;
  long frames_received = 0;
  long frames_displayed = 0;
  long decode_errors = 0;

  PublishedMessage message;
  protocol::FrameMessage frame;
  std::string encoded;
  std::map<std::string, ModelReadiness> readiness;
  ViewRunTracker runs;
  while (true) {
    const ReceiveOutcome outcome = receive_published(
        socket, Clock::now() + std::chrono::milliseconds(view_receive_slice_ms), message);
    if (outcome == ReceiveOutcome::interrupted) break;
    const Clock::time_point now = Clock::now();
    if (outcome == ReceiveOutcome::malformed) {
      ++messages;
      ++decode_errors;
    } else if (outcome == ReceiveOutcome::message) {
      ++messages;
      const std::span<const std::byte> bytes(message.payload);
      const protocol::DecodeResult<protocol::MessageHeader> header = protocol::peek_header(bytes);
      if (!header || !protocol::topic_matches(message.topic, *header)) {
        ++decode_errors;
      } else if (header->type == protocol::MessageType::frame) {
        const bool smoothed = (header->flags & 0x02) != 0;
        if (smoothed == want_smoothed) {
          const bool stale = now - followed_last_frame > stream_switch_after;
          if (followed.empty() ||
              (options_.stream.empty() && header->stream != followed && stale)) {
            followed = header->stream;
            have_pending = false;
            skipped = 0;
          }
          if (header->stream == followed) {
            ++frames_received;
            if (have_pending) ++skipped;
            pending.swap(message.payload);
            have_pending = true;
            pending_receive_ns = unix_time_ns();
            followed_last_frame = now;
          }
        }
      } else if (header->type == protocol::MessageType::metadata) {
        const protocol::DecodeResult<protocol::MetadataMessage> meta =
            protocol::decode_metadata(bytes);
        if (meta) {
          ModelReadiness& r = readiness[meta->stream];
          if (r.session_id != meta->session_id) r = {meta->session_id, {}};
          r.ready_by_version[meta->metadata_version] =
              meta->model_state == protocol::ModelState::ready;
          if (r.ready_by_version.size() > remembered_versions) {
            r.ready_by_version.erase(r.ready_by_version.begin());
          }
          const std::uint32_t run =
              runs.observe(meta->stream, meta->session_id, meta->metadata_version);
          server_.publish_text("meta:" + meta->stream, metadata_json(*meta, run).dump());
        } else {
          ++decode_errors;
        }
      } else if (header->type == protocol::MessageType::status) {
        const protocol::DecodeResult<protocol::StatusMessage> status =
            protocol::decode_status(bytes);
        if (status) {
          const nlohmann::json json = {{"type", "status"},
                                       {"stream", status->stream},
                                       {"run", runs.current(status->stream)},
                                       {"session_id", std::to_string(status->session_id)},
                                       {"time_ns", status->time_ns},
                                       {"message", status->message},
                                       {"details", status->details}};
          server_.publish_text("status:" + status->stream, json.dump());
        } else {
          ++decode_errors;
        }
      } else if (header->type == protocol::MessageType::end_of_stream) {
        const protocol::DecodeResult<protocol::EndOfStreamMessage> end =
            protocol::decode_end_of_stream(bytes);
        if (end) {
          const nlohmann::json json = {{"type", "eos"},
                                       {"stream", end->stream},
                                       {"run", runs.end(end->stream)},
                                       {"session_id", std::to_string(end->session_id)},
                                       {"frame_count", end->frame_count},
                                       {"last_source_frame", end->last_source_frame}};
          server_.publish_text("eos:" + end->stream, json.dump());
        }
      }
    }

    if (have_pending && now - last_display >= display_period) {
      if (protocol::decode_frame_into(pending, frame)) {
        ViewFrameExtras extras;
        extras.frames_skipped = skipped;
        extras.run = static_cast<std::uint16_t>(
            runs.observe(frame.stream, frame.session_id, frame.metadata_version));
        if (const auto r = readiness.find(frame.stream);
            r != readiness.end() && r->second.session_id == frame.session_id) {
          const auto v = r->second.ready_by_version.find(frame.metadata_version);
          extras.warming_up = v != r->second.ready_by_version.end() && !v->second;
        }
        extras.latency_ms =
            frame.capture_time_ns != 0
                ? static_cast<double>(pending_receive_ns - frame.capture_time_ns) / 1e6
                : std::numeric_limits<double>::quiet_NaN();
        encode_view_frame(frame, extras, frame.predictors, encoded);
        server_.publish_frame(encoded);
        ++frames_displayed;
      } else {
        ++decode_errors;
      }
      have_pending = false;
      skipped = 0;
      last_display = now;
    }
    if (now - last_viewer_status >= viewer_status_period) {
      const ViewServer::Stats s = server_.stats();
      const nlohmann::json json = {{"type", "viewer"},
                                   {"stream", followed},
                                   {"messages", messages},
                                   {"frames_received", frames_received},
                                   {"frames_displayed", frames_displayed},
                                   {"decode_errors", decode_errors},
                                   {"browsers", s.clients},
                                   {"frames_sent", s.frames_sent},
                                   {"frames_dropped_slow_browser", s.frames_dropped}};
      server_.publish_text("viewer", json.dump());
      last_viewer_status = now;
    }
  }
  return 0;
}

}  // namespace markerfill::clients
