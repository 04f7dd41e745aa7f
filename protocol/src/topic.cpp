#include "markerfill/protocol/topic.hpp"

namespace markerfill::protocol {

const char* to_string(TopicKind kind) {
  switch (kind) {
    case TopicKind::live:
      return "live";
    case TopicKind::smoothed:
      return "smoothed";
    case TopicKind::meta:
      return "meta";
    case TopicKind::status:
    case TopicKind::daemon_status:
      return "status";
    case TopicKind::eos:
      return "eos";
  }
  return "invalid";
}

std::optional<TopicKind> parse_topic_kind(std::string_view suffix) {
  for (TopicKind k :
       {TopicKind::live, TopicKind::smoothed, TopicKind::meta, TopicKind::status, TopicKind::eos}) {
    if (suffix == to_string(k)) return k;
  }
  return std::nullopt;
}

std::string topic(std::string_view stream, TopicKind kind) {
  if (kind == TopicKind::daemon_status) return std::string(daemon_status_topic);
  if (!is_valid_stream_name(stream)) return {};
  std::string text;
  const std::string_view suffix = to_string(kind);
  text.reserve(stream.size() + 1 + suffix.size());
  text.append(stream).append("/").append(suffix);
  return text;
}

std::string stream_subscription_prefix(std::string_view stream) {
  if (!is_valid_stream_name(stream)) return {};
  std::string text(stream);
  text.push_back('/');
  return text;
}

std::optional<ParsedTopic> parse_topic(std::string_view text) {
  if (text == daemon_status_topic) return ParsedTopic{{}, TopicKind::daemon_status};
  const std::size_t slash = text.find('/');
  if (slash == std::string_view::npos) return std::nullopt;
  const std::string_view stream = text.substr(0, slash);
  const std::optional<TopicKind> kind = parse_topic_kind(text.substr(slash + 1));
  if (!kind || !is_valid_stream_name(stream)) return std::nullopt;
  return ParsedTopic{stream, *kind};
}

std::optional<TopicKind> publish_kind(const MessageHeader& header) {
  switch (header.type) {
    case MessageType::frame:
      return (header.flags & frame_flag_smoothed) != 0 ? TopicKind::smoothed : TopicKind::live;
    case MessageType::metadata:
      return TopicKind::meta;
    case MessageType::end_of_stream:
      return TopicKind::eos;
    case MessageType::status:
      return header.stream.empty() ? TopicKind::daemon_status : TopicKind::status;
    case MessageType::control:
      return std::nullopt;
  }
  return std::nullopt;
}

std::string publish_topic(const MessageHeader& header) {
  const std::optional<TopicKind> kind = publish_kind(header);
  return kind ? topic(header.stream, *kind) : std::string{};
}

bool topic_matches(std::string_view topic_text, const MessageHeader& header) {
  const std::optional<ParsedTopic> parsed = parse_topic(topic_text);
  const std::optional<TopicKind> kind = publish_kind(header);
  return parsed && kind && parsed->kind == *kind && parsed->stream == header.stream;
}

}  // namespace markerfill::protocol
