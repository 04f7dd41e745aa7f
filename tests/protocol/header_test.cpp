#include "markerfill/protocol/header.hpp"

#include <gtest/gtest.h>

#include <set>
#include <string>

#include "test_support.hpp"

namespace markerfill::protocol {
namespace {

TEST(StreamName, AcceptsExactlyTheDocumentedCharset) {
  EXPECT_TRUE(is_valid_stream_name("a"));
  EXPECT_TRUE(is_valid_stream_name("Subject_01.trial-2"));
  EXPECT_TRUE(is_valid_stream_name(std::string(64, 'z')));
  EXPECT_FALSE(is_valid_stream_name(""));
  EXPECT_FALSE(is_valid_stream_name(std::string(65, 'z')));
  for (int c = 0; c < 256; ++c) {
    const bool allowed = (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') ||
                         (c >= '0' && c <= '9') || c == '_' || c == '.' || c == '-';
    const std::string name = std::string("ab") + static_cast<char>(c);
    EXPECT_EQ(is_valid_stream_name(name), allowed) << c;
  }
}

TEST(BodyOffset, IsTheNextMultipleOfEight) {
  EXPECT_EQ(body_offset_for(0), 16u);
  EXPECT_EQ(body_offset_for(3), 16u);
  EXPECT_EQ(body_offset_for(4), 24u);
  EXPECT_EQ(body_offset_for(11), 24u);
  EXPECT_EQ(body_offset_for(12), 32u);
  EXPECT_EQ(body_offset_for(64), 80u);
  for (std::size_t n = 0; n <= 255; ++n) {
    const std::size_t offset = body_offset_for(n);
    EXPECT_EQ(offset % 8, 0u);
    EXPECT_GE(offset, 13 + n);
    EXPECT_LT(offset, 13 + n + 8);
  }
}

TEST(PeekHeader, ReadsTypeStreamAndLengthOfEveryMessageType) {
  test::Rng rng(11);
  const FrameMessage frame = test::random_frame(rng, 5, true);
  const MetadataMessage metadata = test::random_metadata(rng, 3);
  const EndOfStreamMessage eos = test::random_end_of_stream(rng);
  const StatusMessage status = test::random_status(rng, false);
  const StatusMessage daemon_status = test::random_status(rng, true);
  const ControlMessage control = test::random_control(rng, false);
  const struct {
    Message message;
    MessageType type;
    std::string stream;
  } cases[] = {
      {frame, MessageType::frame, frame.stream},
      {metadata, MessageType::metadata, metadata.stream},
      {eos, MessageType::end_of_stream, eos.stream},
      {status, MessageType::status, status.stream},
      {daemon_status, MessageType::status, ""},
      {control, MessageType::control, control.stream},
  };
  for (const auto& c : cases) {
    const std::vector<std::byte> bytes = test::encode_or_die(c.message);
    const DecodeResult<MessageHeader> header = peek_header(bytes);
    ASSERT_TRUE(header.ok()) << to_string(header.error());
    EXPECT_EQ(header->type, c.type);
    EXPECT_EQ(header->version, protocol_version);
    EXPECT_EQ(header->stream, c.stream);
    EXPECT_EQ(header->total_length, bytes.size());
    EXPECT_EQ(header->body_offset, body_offset_for(c.stream.size()));
    EXPECT_EQ(header->stream.data(), reinterpret_cast<const char*>(bytes.data()) + 13);
    EXPECT_EQ(message_type(c.message), c.type);
  }
}

TEST(PeekHeader, DoesNotLookAtTheBody) {
  // A frame whose body is garbage still has a readable header; only decoding rejects it.
  const std::vector<std::byte> body(7, std::byte{0xFF});
  const std::vector<std::byte> bytes = test::raw_message(1, 0, "walk", body);
  const DecodeResult<MessageHeader> header = peek_header(bytes);
  ASSERT_TRUE(header.ok());
  EXPECT_EQ(header->stream, "walk");
  FrameMessage frame;
  EXPECT_EQ(decode_frame_into(bytes, frame), DecodeStatus(DecodeError::too_short));
}

TEST(ErrorNames, AreDistinctAndStable) {
  EXPECT_STREQ(to_string(DecodeError::too_short), "too_short");
  EXPECT_STREQ(to_string(DecodeError::marker_count_mismatch), "marker_count_mismatch");
  EXPECT_STREQ(to_string(EncodeError::size_mismatch), "size_mismatch");
  std::set<std::string> names;
  for (int e = 0; e <= static_cast<int>(DecodeError::bad_predictor); ++e) {
    names.insert(to_string(static_cast<DecodeError>(e)));
  }
  EXPECT_EQ(names.size(), static_cast<std::size_t>(DecodeError::bad_predictor) + 1);
  EXPECT_EQ(names.count("unknown_error"), 0u);
}

}  // namespace
}  // namespace markerfill::protocol
