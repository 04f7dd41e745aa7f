#include "markerfill/protocol/topic.hpp"

#include <gtest/gtest.h>

#include "markerfill/protocol/codec.hpp"
#include "test_support.hpp"

namespace markerfill::protocol {
namespace {

constexpr TopicKind stream_kinds[] = {TopicKind::live, TopicKind::smoothed, TopicKind::meta,
                                      TopicKind::status, TopicKind::eos};

TEST(Topic, SpellsTheDocumentedNames) {
  EXPECT_EQ(topic("walk", TopicKind::live), "walk/live");
  EXPECT_EQ(topic("walk", TopicKind::smoothed), "walk/smoothed");
  EXPECT_EQ(topic("walk", TopicKind::meta), "walk/meta");
  EXPECT_EQ(topic("walk", TopicKind::status), "walk/status");
  EXPECT_EQ(topic("walk", TopicKind::eos), "walk/eos");
  EXPECT_EQ(topic("", TopicKind::daemon_status), "$daemon/status");
  EXPECT_EQ(topic("bad name", TopicKind::live), "");
  EXPECT_EQ(topic("", TopicKind::live), "");
  EXPECT_EQ(stream_subscription_prefix("walk"), "walk/");
  EXPECT_EQ(stream_subscription_prefix("$daemon"), "");
}

TEST(Topic, ParseInvertsTopicForRandomStreams) {
  for (std::uint64_t seed = 0; seed < 200; ++seed) {
    test::Rng rng(seed);
    const std::string stream = test::random_stream_name(rng);
    for (TopicKind kind : stream_kinds) {
      const std::string text = topic(stream, kind);
      const std::optional<ParsedTopic> parsed = parse_topic(text);
      ASSERT_TRUE(parsed.has_value()) << text;
      EXPECT_EQ(parsed->stream, stream);
      EXPECT_EQ(parsed->kind, kind);
      // SUB prefix matching: a stream's prefix matches its own topics only.
      EXPECT_TRUE(text.starts_with(stream_subscription_prefix(stream)));
      const std::string other = topic(stream + "x", kind);
      EXPECT_FALSE(other.starts_with(stream_subscription_prefix(stream)));
    }
  }
  const std::optional<ParsedTopic> daemon = parse_topic("$daemon/status");
  ASSERT_TRUE(daemon.has_value());
  EXPECT_EQ(daemon->kind, TopicKind::daemon_status);
  EXPECT_EQ(daemon->stream, "");
}

TEST(Topic, ParseRejectsMalformedTopics) {
  for (const char* text :
       {"", "walk", "walk/", "/live", "walk/Live", "walk/live/", "walk/live ", "wa lk/live",
        "a/b/live", "$daemon/live", "$daemon/status/x", "walk/daemon_status", "$daemon"}) {
    EXPECT_FALSE(parse_topic(text).has_value()) << text;
  }
  EXPECT_FALSE(parse_topic(std::string(65, 'a') + "/live").has_value());
  EXPECT_TRUE(parse_topic(std::string(64, 'a') + "/live").has_value());
}

TEST(Topic, PublishTopicFollowsMessageTypeAndFlags) {
  test::Rng rng(5);
  FrameMessage frame = test::random_frame(rng, 4, true);
  frame.stream = "walk";
  frame.smoothed = false;
  MetadataMessage metadata = test::random_metadata(rng, 4);
  metadata.stream = "walk";
  EndOfStreamMessage eos = test::random_end_of_stream(rng);
  eos.stream = "walk";
  StatusMessage status = test::random_status(rng, false);
  status.stream = "walk";
  FrameMessage smoothed = frame;
  smoothed.smoothed = true;
  const struct {
    Message message;
    std::string expected;
  } cases[] = {{frame, "walk/live"},
               {smoothed, "walk/smoothed"},
               {metadata, "walk/meta"},
               {eos, "walk/eos"},
               {status, "walk/status"},
               {test::random_status(rng, true), "$daemon/status"},
               {test::random_control(rng, false), ""}};
  for (const auto& c : cases) {
    const std::vector<std::byte> bytes = test::encode_or_die(c.message);
    const DecodeResult<MessageHeader> header = peek_header(bytes);
    ASSERT_TRUE(header.ok());
    EXPECT_EQ(publish_topic(*header), c.expected);
    EXPECT_EQ(topic_matches(c.expected, *header), !c.expected.empty());
    EXPECT_FALSE(topic_matches("other/live", *header));
  }
}

}  // namespace
}  // namespace markerfill::protocol
