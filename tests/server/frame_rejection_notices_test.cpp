#include "markerfill/server/frame_rejection_notices.hpp"

#include <gtest/gtest.h>

#include <string>
#include <utility>
#include <vector>

#include "markerfill/protocol/codec.hpp"
#include "markerfill/protocol/topic.hpp"

namespace markerfill::server {
namespace {

// The statuses a notice publisher sent, decoded.
class StatusSink final : public Publisher {
 public:
  bool publish(std::string_view topic, std::span<const std::byte> payload) override {
    protocol::DecodeResult<protocol::Message> decoded = protocol::decode(payload);
    EXPECT_TRUE(decoded.ok());
    if (decoded && std::holds_alternative<protocol::StatusMessage>(*decoded)) {
      statuses.emplace_back(std::string(topic), std::get<protocol::StatusMessage>(*decoded));
    }
    return true;
  }
  std::vector<std::pair<std::string, protocol::StatusMessage>> statuses;
};

std::vector<std::byte> frame_bytes(std::uint64_t sequence, std::int64_t capture_time_ns) {
  protocol::FrameMessage frame;
  frame.stream = "cam";
  frame.sequence = sequence;
  frame.source_frame = static_cast<std::int64_t>(sequence) + 1;
  frame.capture_time_ns = capture_time_ns;
  frame.positions_mm = {1.0, 2.0, 3.0};
  frame.states = {protocol::MarkerState::observed};
  std::vector<std::byte> bytes;
  EXPECT_TRUE(protocol::encode(frame, bytes).ok());
  return bytes;
}

constexpr std::int64_t kMs = 1'000'000;

// The first rejection is told at once, the ones after it at most once per interval, and flush
// tells the rest; each notice carries the running count and the last frame's numbers.
TEST(FrameRejectionNotices, FirstAtOnceThenRateLimitedThenFlushed) {
  StatusSink sink;
  FrameRejectionNotices notices(sink, 77, 200 * kMs);
  for (std::uint64_t s = 0; s < 50; ++s) {
    notices.rejected("cam", "stream_ended", "127.0.0.1", protocol::MessageType::frame,
                     frame_bytes(s, 1000 + static_cast<std::int64_t>(s)),
                     static_cast<std::int64_t>(s) * kMs, 5);
  }
  // The 50 arrive within 49 ms: only the first is told.
  ASSERT_EQ(sink.statuses.size(), 1U);
  const auto& [topic, first] = sink.statuses.front();
  EXPECT_EQ(topic, protocol::topic("cam", protocol::TopicKind::status));
  EXPECT_EQ(first.session_id, 77U);
  EXPECT_EQ(first.details["rejected"], "stream_ended");
  EXPECT_EQ(first.details["peer"], "127.0.0.1");
  EXPECT_EQ(first.details["rejected_count"], 1);
  EXPECT_EQ(first.details["frame"]["sequence"], 0);
  EXPECT_NE(first.message.find("rejected: stream_ended"), std::string::npos) << first.message;

  notices.rejected("cam", "stream_ended", "127.0.0.1", protocol::MessageType::frame,
                   frame_bytes(50, 1050), 250 * kMs, 5);
  ASSERT_EQ(sink.statuses.size(), 2U);
  EXPECT_EQ(sink.statuses.back().second.details["rejected_count"], 51);
  EXPECT_EQ(sink.statuses.back().second.details["frame"]["capture_time_ns"], 1050);

  notices.rejected("cam", "stream_ended", "127.0.0.1", protocol::MessageType::frame,
                   frame_bytes(51, 1051), 260 * kMs, 5);
  EXPECT_EQ(sink.statuses.size(), 2U);
  notices.flush(300 * kMs, 5);
  ASSERT_EQ(sink.statuses.size(), 3U);
  EXPECT_EQ(sink.statuses.back().second.details["rejected_count"], 52);
  EXPECT_EQ(sink.statuses.back().second.details["frame"]["sequence"], 51);
  notices.flush(400 * kMs, 5);
  EXPECT_EQ(sink.statuses.size(), 3U) << "nothing new to tell";
}

// Each (stream, reason, peer) has its own count; an EndOfStream has no frame numbers; keys
// beyond the limit are not tracked and an invalid stream name is never published to.
TEST(FrameRejectionNotices, KeysAreSeparateAndBounded) {
  StatusSink sink;
  FrameRejectionNotices notices(sink, 1);
  notices.rejected("cam", "not_stream_owner", "bob", protocol::MessageType::frame,
                   frame_bytes(0, 1), 0, 0);
  notices.rejected("cam", "not_stream_owner", "eve", protocol::MessageType::frame,
                   frame_bytes(0, 1), 0, 0);
  notices.rejected("cam", "unknown_stream", "bob", protocol::MessageType::end_of_stream, {}, 0, 0);
  ASSERT_EQ(sink.statuses.size(), 3U);
  EXPECT_EQ(sink.statuses[1].second.details["peer"], "eve");
  EXPECT_EQ(sink.statuses[1].second.details["rejected_count"], 1);
  EXPECT_EQ(sink.statuses[2].second.details["message_type"], "end_of_stream");
  EXPECT_FALSE(sink.statuses[2].second.details.contains("frame"));

  notices.rejected("bad/name", "unknown_stream", "bob", protocol::MessageType::frame,
                   frame_bytes(0, 1), 0, 0);
  EXPECT_EQ(sink.statuses.size(), 3U);

  StatusSink many;
  FrameRejectionNotices bounded(many, 1);
  for (std::size_t k = 0; k < FrameRejectionNotices::max_keys + 10; ++k) {
    std::string stream = "s";  // not "s" + …: a GCC 12 -Wrestrict false positive
    stream += std::to_string(k);
    bounded.rejected(stream, "unknown_stream", "p", protocol::MessageType::frame, frame_bytes(0, 1),
                     0, 0);
  }
  EXPECT_EQ(many.statuses.size(), FrameRejectionNotices::max_keys);
}

}  // namespace
}  // namespace markerfill::server
