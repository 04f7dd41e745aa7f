// Untrusted bytes: every decoder returns a typed error or a valid message, never crashes or
// throws. Run under ASan+UBSan in CI.

#include <gtest/gtest.h>

#include <limits>

#include "markerfill/protocol/codec.hpp"
#include "test_support.hpp"

namespace markerfill::protocol {
namespace {

// Decodes with every entry point and checks they agree. When the bytes are a valid message,
// returns it; a frame must then re-encode to exactly the same bytes (one encoding per frame),
// any other type must survive a second round trip unchanged.
DecodeResult<Message> decode_everywhere(std::span<const std::byte> bytes,
                                        const DecodeOptions& options = {}) {
  DecodeResult<Message> result = decode(bytes, options);
  const DecodeResult<MessageHeader> header = peek_header(bytes, options);
  FrameMessage frame;
  const DecodeStatus frame_status = decode_frame_into(bytes, frame, options);
  if (!header.ok()) {
    EXPECT_FALSE(result.ok());
    if (!result.ok()) {
      EXPECT_EQ(result.error(), header.error());
    }
    EXPECT_EQ(frame_status, DecodeStatus(header.error()));
    return result;
  }
  if (header->type != MessageType::frame) {
    EXPECT_EQ(frame_status, DecodeStatus(DecodeError::unexpected_type));
  } else if (result.ok()) {
    EXPECT_TRUE(frame_status.ok());
    EXPECT_EQ(frame, std::get<FrameMessage>(*result));
  } else {
    EXPECT_EQ(frame_status, DecodeStatus(result.error()));
  }
  if (result.ok()) {
    EXPECT_EQ(message_type(*result), header->type);
    std::vector<std::byte> again;
    EXPECT_TRUE(encode(*result, again).ok());
    if (header->type == MessageType::frame) {
      EXPECT_TRUE(std::equal(again.begin(), again.end(), bytes.begin(), bytes.end()));
    } else {
      const DecodeResult<Message> twice = decode(again, options);
      EXPECT_TRUE(twice.ok());
      if (twice.ok()) {
        std::vector<std::byte> thrice;
        EXPECT_TRUE(encode(*twice, thrice).ok());
        EXPECT_EQ(again, thrice);
      }
    }
  }
  return result;
}

DecodeError decode_error(std::span<const std::byte> bytes, const DecodeOptions& options = {}) {
  const DecodeResult<Message> result = decode_everywhere(bytes, options);
  EXPECT_FALSE(result.ok());
  return result.ok() ? DecodeError::unexpected_type : result.error();
}

TEST(HostileInput, EveryTruncationIsRejected) {
  test::Rng rng(101);
  for (const std::vector<std::byte>& bytes : test::sample_encodings(rng)) {
    ASSERT_TRUE(decode_everywhere(bytes).ok());
    for (std::size_t length = 0; length < bytes.size(); ++length) {
      const std::span<const std::byte> prefix(bytes.data(), length);
      const DecodeError expected = length < 13 ? DecodeError::too_short : DecodeError::bad_length;
      ASSERT_EQ(decode_error(prefix), expected) << length << " of " << bytes.size();
    }
  }
}

TEST(HostileInput, TruncationsWithAConsistentLengthFieldAreRejectedByTheBodyCheck) {
  // Patch the total length so the header agrees, then the body must be found wanting.
  test::Rng rng(102);
  for (const std::vector<std::byte>& original : test::sample_encodings(rng)) {
    const DecodeResult<MessageHeader> header = peek_header(original);
    ASSERT_TRUE(header.ok());
    for (std::size_t length = header->body_offset; length < original.size(); ++length) {
      std::vector<std::byte> bytes(original.begin(),
                                   original.begin() + static_cast<std::ptrdiff_t>(length));
      test::patch_u32(bytes, 8, static_cast<std::uint32_t>(length));
      const DecodeError error = decode_error(bytes);
      switch (header->type) {
        case MessageType::frame:
          EXPECT_TRUE(error == DecodeError::too_short ||
                      error == DecodeError::marker_count_mismatch)
              << to_string(error);
          break;
        case MessageType::end_of_stream:
          EXPECT_EQ(error, DecodeError::too_short);
          break;
        default:
          EXPECT_EQ(error, DecodeError::bad_json);
      }
    }
  }
}

TEST(HostileInput, RandomByteFlipsGiveAnErrorOrACanonicalMessage) {
  std::size_t accepted = 0;
  std::size_t rejected = 0;
  for (std::uint64_t seed = 0; seed < 100; ++seed) {
    test::Rng rng(1000 + seed);
    for (const std::vector<std::byte>& original : test::sample_encodings(rng)) {
      for (int trial = 0; trial < 20; ++trial) {
        std::vector<std::byte> bytes = original;
        const std::size_t flips = 1 + rng() % 3;
        for (std::size_t f = 0; f < flips; ++f) {
          bytes[rng() % bytes.size()] ^= static_cast<std::byte>(1 + rng() % 255);
        }
        (decode_everywhere(bytes).ok() ? accepted : rejected) += 1;
      }
    }
  }
  // Both outcomes occur: flips in positions are accepted, flips in the header are not.
  EXPECT_GT(accepted, 100u);
  EXPECT_GT(rejected, 100u);
}

TEST(HostileInput, RandomGarbageOfManyLengthsIsRejected) {
  test::Rng rng(103);
  std::vector<std::byte> bytes;
  for (std::size_t length = 0; length < 3000; length += 1 + length / 16) {
    for (int trial = 0; trial < 8; ++trial) {
      bytes.resize(length);
      for (std::byte& b : bytes) b = static_cast<std::byte>(rng());
      const DecodeError expected = length < 13 ? DecodeError::too_short : DecodeError::bad_magic;
      ASSERT_EQ(decode_error(bytes), expected) << length;
      // The same garbage behind a valid magic and version exercises the later checks.
      if (length >= 13) {
        bytes[0] = std::byte{'M'};
        bytes[1] = std::byte{'K'};
        bytes[2] = std::byte{'F'};
        bytes[3] = std::byte{'L'};
        bytes[4] = std::byte{protocol_version & 0xFF};
        bytes[5] = std::byte{protocol_version >> 8};
        bytes[6] = static_cast<std::byte>(1 + rng() % 5);
        bytes[7] = static_cast<std::byte>(rng() % 4);
        test::patch_u32(bytes, 8, static_cast<std::uint32_t>(length));
        (void)decode_everywhere(bytes);
      }
    }
  }
}

TEST(HostileInput, RandomBodiesBehindValidHeadersNeverCrash) {
  for (std::uint64_t seed = 0; seed < 300; ++seed) {
    test::Rng rng(seed);
    std::vector<std::byte> body(rng() % 400);
    for (std::byte& b : body) b = static_cast<std::byte>(rng() % 4 == 0 ? 0 : rng());
    const auto type = static_cast<std::uint8_t>(1 + rng() % 5);
    const auto flags = static_cast<std::uint8_t>(type == 1 ? rng() % 4 : 0);
    std::vector<std::byte> bytes = test::raw_message(type, flags, "s", body);
    if (type == 1 && body.size() >= 56) {
      // A marker count consistent with the length, so the states and padding checks run.
      const std::size_t per_marker = (flags & 1) ? 29 : 25;
      const std::size_t markers = (body.size() - 56) / per_marker;
      test::patch_u32(bytes, 16 + 52, static_cast<std::uint32_t>(markers));
      bytes.resize(encoded_frame_bytes(1, markers, (flags & 1) != 0 && markers > 0));
      test::patch_u32(bytes, 8, static_cast<std::uint32_t>(bytes.size()));
    }
    (void)decode_everywhere(bytes);
  }
}

TEST(HostileInput, WrongMagicOrVersionOrType) {
  const std::vector<std::byte> valid = test::encode_or_die(test::example_frame());
  for (std::size_t i = 0; i < 4; ++i) {
    for (int v = 0; v < 256; ++v) {
      std::vector<std::byte> bytes = valid;
      if (std::to_integer<int>(bytes[i]) == v) continue;
      bytes[i] = static_cast<std::byte>(v);
      ASSERT_EQ(decode_error(bytes), DecodeError::bad_magic) << i << " " << v;
    }
  }
  for (std::uint32_t version : {0u, 1u, 3u, 0x100u, 0x0201u, 0xFFFFu}) {
    std::vector<std::byte> bytes = valid;
    bytes[4] = static_cast<std::byte>(version & 0xFF);
    bytes[5] = static_cast<std::byte>(version >> 8);
    EXPECT_EQ(decode_error(bytes), DecodeError::unsupported_version) << version;
  }
  for (int type = 0; type < 256; ++type) {
    if (type >= 1 && type <= 5) continue;
    std::vector<std::byte> bytes = valid;
    bytes[6] = static_cast<std::byte>(type);
    ASSERT_EQ(decode_error(bytes), DecodeError::unknown_type) << type;
  }
  for (int flags = 4; flags < 256; ++flags) {
    std::vector<std::byte> bytes = valid;
    bytes[7] = static_cast<std::byte>(flags);
    ASSERT_EQ(decode_error(bytes), DecodeError::bad_flags) << flags;
  }
}

TEST(HostileInput, MarkerCountDisagreeingWithLengthAllocatesNothing) {
  const std::vector<std::byte> valid = test::encode_or_die(test::example_frame());
  constexpr std::size_t count_offset = 24 + 52;
  for (std::uint32_t count : {0u, 1u, 2u, 4u, 5u, 1000u, 0x7FFFFFFFu, 0xFFFFFFFFu}) {
    std::vector<std::byte> bytes = valid;
    test::patch_u32(bytes, count_offset, count);
    FrameMessage frame;
    const DecodeStatus status = decode_frame_into(bytes, frame);
    EXPECT_EQ(status, DecodeStatus(count == 0 ? DecodeError::bad_flags
                                              : DecodeError::marker_count_mismatch))
        << count;
    EXPECT_EQ(frame.positions_mm.capacity(), 0u);
    EXPECT_EQ(frame.states.capacity(), 0u);
    EXPECT_EQ(frame.sd_mm.capacity(), 0u);
    (void)decode_error(bytes);
  }
  // Toggling the sd flag changes the expected length.
  std::vector<std::byte> bytes = valid;
  bytes[7] = std::byte{0};
  EXPECT_EQ(decode_error(bytes), DecodeError::marker_count_mismatch);
}

TEST(HostileInput, SdFlagWithoutMarkersIsBadFlags) {
  FrameMessage frame = test::example_frame();
  frame.positions_mm.clear();
  frame.states.clear();
  frame.predictors.clear();
  frame.sd_mm.clear();
  std::vector<std::byte> bytes = test::encode_or_die(frame);
  ASSERT_TRUE(decode_everywhere(bytes).ok());
  bytes[7] = std::byte{frame_flag_has_sd};
  EXPECT_EQ(decode_error(bytes), DecodeError::bad_flags);
}

TEST(HostileInput, BadStateBytesAndNonzeroPadding) {
  const std::vector<std::byte> valid = test::encode_or_die(test::example_frame());
  constexpr std::size_t states_offset = 24 + 56 + 72;
  for (int v = 8; v < 256; ++v) {
    std::vector<std::byte> bytes = valid;
    bytes[states_offset + static_cast<std::size_t>(v % 3)] = static_cast<std::byte>(v);
    ASSERT_EQ(decode_error(bytes), DecodeError::bad_state) << v;
  }
  for (std::size_t i : {17u, 18u, 23u, 158u, 159u}) {  // after the name, before the sd block
    std::vector<std::byte> bytes = valid;
    bytes[i] = std::byte{1};
    EXPECT_EQ(decode_error(bytes), DecodeError::bad_padding) << i;
  }
}

TEST(HostileInput, PredictorBytesWithUndefinedBitsAreBadPredictor) {
  const std::vector<std::byte> valid = test::encode_or_die(test::example_frame());
  constexpr std::size_t predictors_offset = 24 + 56 + 72 + 3;
  for (int v = 0; v < 256; ++v) {
    std::vector<std::byte> bytes = valid;
    bytes[predictors_offset + static_cast<std::size_t>(v % 3)] = static_cast<std::byte>(v);
    if (v <= predictor_bits_defined) {
      EXPECT_TRUE(decode_everywhere(bytes).ok()) << v;
    } else {
      ASSERT_EQ(decode_error(bytes), DecodeError::bad_predictor) << v;
    }
  }
  FrameMessage frame = test::example_frame();
  std::vector<std::byte> out;
  frame.predictors[1] = 0x20;
  EXPECT_EQ(encode(frame, out).error(), EncodeError::bad_predictor);
  frame.predictors.resize(2);
  EXPECT_EQ(encode(frame, out).error(), EncodeError::size_mismatch);
}

TEST(HostileInput, OversizeIsRejectedBeforeAnythingElse) {
  DecodeOptions options;
  options.max_message_bytes = 100;
  std::vector<std::byte> garbage(101, std::byte{0x5A});
  EXPECT_EQ(decode_error(garbage, options), DecodeError::too_large);
  garbage.resize(100);
  EXPECT_EQ(decode_error(garbage, options), DecodeError::bad_magic);

  // Declared length over the cap, buffer under it.
  std::vector<std::byte> bytes = test::encode_or_die(test::example_frame());
  options.max_message_bytes = 1000;
  test::patch_u32(bytes, 8, 1001);
  EXPECT_EQ(decode_error(bytes, options), DecodeError::too_large);
  test::patch_u32(bytes, 8, 0xFFFFFFFFu);
  EXPECT_EQ(decode_error(bytes), DecodeError::too_large);

  // A real frame just over and just under a custom cap.
  test::Rng rng(9);
  const FrameMessage frame = test::random_frame(rng, 300, true);
  bytes = test::encode_or_die(frame);
  options.max_message_bytes = bytes.size() - 1;
  EXPECT_EQ(decode_error(bytes, options), DecodeError::too_large);
  options.max_message_bytes = bytes.size();
  EXPECT_TRUE(decode_everywhere(bytes, options).ok());
}

TEST(HostileInput, BadStreamNamesInTheHeader) {
  const std::vector<std::byte> body(24);
  for (int c = 0; c < 256; ++c) {
    const bool allowed = (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') ||
                         (c >= '0' && c <= '9') || c == '_' || c == '.' || c == '-';
    const std::string name = std::string("ab") + static_cast<char>(c);
    const std::vector<std::byte> bytes = test::raw_message(3, 0, name, body);
    if (allowed) {
      EXPECT_TRUE(decode_everywhere(bytes).ok()) << c;
    } else {
      ASSERT_EQ(decode_error(bytes), DecodeError::bad_name) << c;
    }
  }
  EXPECT_TRUE(decode_everywhere(test::raw_message(3, 0, std::string(64, 'n'), body)).ok());
  for (std::size_t length : {65u, 100u, 255u}) {
    EXPECT_EQ(decode_error(test::raw_message(3, 0, std::string(length, 'n'), body)),
              DecodeError::bad_name)
        << length;
  }
  EXPECT_EQ(decode_error(test::raw_message(3, 0, "", body)), DecodeError::bad_name);
  // A name length pointing past the end of the message.
  std::vector<std::byte> bytes = test::raw_message(3, 0, "s", {});
  bytes[12] = std::byte{200};
  EXPECT_EQ(decode_error(bytes), DecodeError::bad_length);
}

}  // namespace
}  // namespace markerfill::protocol
