#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "markerfill/protocol/header.hpp"

namespace markerfill::protocol {

// The first part of every two-part [topic, payload] message the daemon publishes.
enum class TopicKind : std::uint8_t {
  live,           // <stream>/live      Frame from the causal filter
  smoothed,       // <stream>/smoothed  Frame from the fixed-lag smoother
  meta,           // <stream>/meta      Metadata
  status,         // <stream>/status    Status
  eos,            // <stream>/eos       EndOfStream
  daemon_status,  // $daemon/status     Status with an empty stream name
};

const char* to_string(TopicKind kind);  // the suffix: "live", ..., "status" for daemon_status
[[nodiscard]] std::optional<TopicKind> parse_topic_kind(std::string_view suffix);

inline constexpr std::string_view daemon_status_topic = "$daemon/status";

// "<stream>/<kind>", or daemon_status_topic for TopicKind::daemon_status (stream ignored).
// Returns "" when the stream name is not valid; "" is never a valid topic.
[[nodiscard]] std::string topic(std::string_view stream, TopicKind kind);

// The SUB prefix that matches every topic of one stream and no other stream's ("<stream>/").
[[nodiscard]] std::string stream_subscription_prefix(std::string_view stream);

struct ParsedTopic {
  std::string_view stream;  // "" for $daemon/status; points into the parsed text
  TopicKind kind = TopicKind::live;

  friend bool operator==(const ParsedTopic&, const ParsedTopic&) = default;
};

[[nodiscard]] std::optional<ParsedTopic> parse_topic(std::string_view text);

// The kind a message is published under: Frame → live / smoothed by its flag, Metadata → meta,
// EndOfStream → eos, Status → status / daemon_status when its stream is empty. Control is
// never published (std::nullopt).
[[nodiscard]] std::optional<TopicKind> publish_kind(const MessageHeader& header);

// The full topic to publish a message under ("" for Control).
[[nodiscard]] std::string publish_topic(const MessageHeader& header);

// True when a received [topic, payload] pair is consistent: the topic is what
// publish_topic gives for the payload's header.
[[nodiscard]] bool topic_matches(std::string_view topic_text, const MessageHeader& header);

}  // namespace markerfill::protocol
