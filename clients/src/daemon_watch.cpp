#include "daemon_watch.hpp"

#include <charconv>

#include "markerfill/protocol/codec.hpp"
#include "markerfill/protocol/topic.hpp"

namespace markerfill::clients {

namespace {

// ":PORT" of a tcp endpoint, "" otherwise.
std::string tcp_port_suffix(const std::string& endpoint) {
  if (!endpoint.starts_with("tcp://")) return "";
  const std::size_t colon = endpoint.rfind(':');
  return colon == std::string::npos || colon < 6 ? "" : endpoint.substr(colon);
}

}  // namespace

DaemonWatch::DaemonWatch(zmq::context_t& context, const std::string& endpoint,
                         const std::string& stream, const std::string& input_endpoint,
                         const CurveClientArgs& curve)
    : stream_(stream), input_port_(tcp_port_suffix(input_endpoint)) {
  if (endpoint.empty()) return;
  Expected<zmq::socket_t, Error> opened =
      open_subscriber(context, endpoint, curve,
                      {protocol::topic(stream, protocol::TopicKind::status),
                       protocol::topic(stream, protocol::TopicKind::eos),
                       std::string(protocol::daemon_status_topic)},
                      SubscriberQueue::bounded, "watch");
  if (!opened) {
    setup_error_ = opened.error().message;
    return;
  }
  socket_.emplace(std::move(*opened));
}

void DaemonWatch::take(const PublishedMessage& message) {
  const protocol::DecodeResult<protocol::Message> decoded = protocol::decode(message.payload);
  if (!decoded) return;
  if (message.topic == protocol::daemon_status_topic) {
    const auto* status = std::get_if<protocol::StatusMessage>(&*decoded);
    if (status == nullptr) return;
    // Another daemon (its input elsewhere) says nothing about our stream.
    const nlohmann::json& details = status->details;
    const bool ours = input_port_.empty() || !details.is_object() ||
                      !details.contains("input_endpoint") ||
                      !details["input_endpoint"].is_string() ||
                      details["input_endpoint"].get<std::string>().ends_with(input_port_);
    if (ours) {
      connected_ = true;
      if (status->session_id != 0) {
        if (!first_session_) first_session_ = status->session_id;
        if (session_ && *session_ != status->session_id) ++session_changes_;
        session_ = status->session_id;
      }
    } else {
      foreign_ = true;
    }
    return;
  }
  if (!connected_) return;
  if (const auto* eos = std::get_if<protocol::EndOfStreamMessage>(&*decoded)) {
    // An end of stream of a session before a restart is not the end of what we sent last.
    if (!session_ || eos->session_id == *session_) end_seen_ = true;
  } else if (const auto* status = std::get_if<protocol::StatusMessage>(&*decoded)) {
    const nlohmann::json& details = status->details;
    if (status->stream != stream_ || !details.is_object() || !details.contains("rejected") ||
        !details["rejected"].is_string()) {
      return;
    }
    if (!details.contains("rejected_count")) {
      // Metadata refused: ours unless the notice names other metadata (a daemon that names
      // none is taken at its word).
      const auto refused = details.find("metadata");
      if (metadata_ && refused != details.end() && refused->is_object()) {
        const bool same = refused->value("version", std::uint64_t{0}) == metadata_->version &&
                          refused->value("markers", std::uint64_t{0}) == metadata_->markers &&
                          refused->value("rate_hz", -1.0) == metadata_->rate_hz &&
                          refused->value("source", std::string()) == metadata_->source;
        if (!same) return;
      }
      rejection_ = details["rejected"].get<std::string>();
      return;
    }
    FrameRejection rejection;
    if (details["rejected_count"].is_number_unsigned()) {
      rejection.count = details["rejected_count"].get<std::uint64_t>();
    }
    if (details.contains("peer") && details["peer"].is_string()) {
      rejection.peer = details["peer"].get<std::string>();
    }
    if (details.contains("message_type") && details["message_type"].is_string()) {
      rejection.message_type = details["message_type"].get<std::string>();
    }
    bool ours = false;
    if (rejection.message_type == "end_of_stream") {
      ours = end_sent_;
    } else if (const auto frame = details.find("frame");
               frame != details.end() && frame->is_object() && !sent_.empty()) {
      const auto sequence = frame->find("sequence");
      const auto capture = frame->find("capture_time_ns");
      if (sequence != frame->end() && sequence->is_number_unsigned() && capture != frame->end() &&
          capture->is_number_integer()) {
        const auto seq = sequence->get<std::uint64_t>();
        const std::pair<std::uint64_t, std::int64_t>& slot = sent_[seq % sent_.size()];
        ours = slot.first == seq && slot.second == capture->get<std::int64_t>() && slot.second != 0;
      }
    }
    if (!ours) return;
    std::string reason = details["rejected"].get<std::string>();
    if (reason == "unknown_stream") {
      unknown_stream_rejection_ = std::move(rejection);
      metadata_requested_ = true;
      return;
    }
    rejection_ = std::move(reason);
    frame_rejection_ = std::move(rejection);
  }
}

void DaemonWatch::note_metadata(const protocol::MetadataMessage& metadata) {
  metadata_ = SentMetadata{metadata.metadata_version, metadata.marker_names.size(),
                           metadata.rate_hz, metadata.source};
}

void DaemonWatch::note_sent(std::uint64_t sequence, std::int64_t capture_time_ns) {
  // Covers the frames sent between a rejection and our reading of its notice at any rate.
  constexpr std::size_t kRemembered = std::size_t{1} << 16;
  if (sent_.empty()) sent_.assign(kRemembered, {~std::uint64_t{0}, 0});
  sent_[sequence % sent_.size()] = {sequence, capture_time_ns};
}

bool DaemonWatch::wait_connected(std::chrono::milliseconds timeout) {
  if (!socket_) return false;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  PublishedMessage message;
  while (!connected_ && !foreign_) {
    if (receive_published(*socket_, deadline, message) != ReceiveOutcome::message) {
      if (std::chrono::steady_clock::now() >= deadline || interrupted()) break;
      continue;
    }
    take(message);
  }
  return connected_;
}

void DaemonWatch::poll() {
  if (!socket_) return;
  zmq::message_t part;
  while (true) {
    zmq::recv_result_t received;
    try {
      received = socket_->recv(part, zmq::recv_flags::dontwait);
    } catch (const zmq::error_t&) {
      return;
    }
    if (!received) return;
    PublishedMessage message;
    message.topic.assign(static_cast<const char*>(part.data()), part.size());
    std::size_t parts = 1;
    while (part.more() && socket_->recv(part, zmq::recv_flags::none)) {
      if (++parts == 2) {
        const auto* bytes = static_cast<const std::byte*>(part.data());
        message.payload.assign(bytes, bytes + part.size());
      }
    }
    if (parts == 2) take(message);
  }
}

void DaemonWatch::wait_for_end(std::chrono::milliseconds timeout) {
  if (!socket_) return;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  PublishedMessage message;
  while (!end_seen_ && !rejection_) {
    const ReceiveOutcome outcome = receive_published(*socket_, deadline, message);
    if (outcome == ReceiveOutcome::message) {
      take(message);
    } else if (outcome != ReceiveOutcome::malformed) {
      break;
    }
  }
}

std::string default_output_endpoint(const std::string& input) {
  if (!input.starts_with("tcp://")) return "";
  const std::size_t colon = input.rfind(':');
  if (colon == std::string::npos || colon < 6) return "";
  const std::string port_text = input.substr(colon + 1);
  int port = 0;
  const char* const end = port_text.data() + port_text.size();
  const std::from_chars_result parsed = std::from_chars(port_text.data(), end, port);
  if (parsed.ec != std::errc{} || parsed.ptr != end || port < 1 || port >= 65535) return "";
  return input.substr(0, colon + 1) + std::to_string(port + 1);
}

}  // namespace markerfill::clients
