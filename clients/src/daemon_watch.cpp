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
    if (status->stream == stream_ && status->details.is_object() &&
        status->details.contains("rejected") && status->details["rejected"].is_string()) {
      rejection_ = status->details["rejected"].get<std::string>();
    }
  }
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
