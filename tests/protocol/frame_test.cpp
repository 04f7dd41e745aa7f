#include "markerfill/protocol/frame.hpp"

#include <gtest/gtest.h>

#include <cstring>
#include <limits>

#include "markerfill/protocol/codec.hpp"
#include "test_support.hpp"

namespace markerfill::protocol {
namespace {

TEST(FrameLayout, SizesMatchTheDocumentedFormula) {
  // Header 13 + "walk" (4) = 17, padded to 24; body 56 fixed; 24 bytes of xyz, one state byte
  // and one predictor byte per marker; sd block 4-aligned, 4 bytes per marker.
  EXPECT_EQ(encoded_frame_bytes(4, 0, false), 24u + 56u);
  EXPECT_EQ(encoded_frame_bytes(4, 3, false), 24u + 56u + 72u + 3u + 3u);
  EXPECT_EQ(encoded_frame_bytes(4, 3, true), 24u + 56u + 72u + 3u + 3u + 2u + 12u);
  EXPECT_EQ(encoded_frame_bytes(4, 4, true), 24u + 56u + 96u + 4u + 4u + 16u);
  EXPECT_EQ(encoded_frame_bytes(3, 1, false), 16u + 56u + 26u);   // 13 + 3 = 16: no padding
  EXPECT_EQ(encoded_frame_bytes(64, 1, false), 80u + 56u + 26u);  // 13 + 64 = 77 -> 80
  // The largest marker count the u32 field can hold does not overflow the computation.
  const std::uint64_t max_markers = std::numeric_limits<std::uint32_t>::max();
  EXPECT_EQ(encoded_frame_bytes(4, max_markers, true), 24u + 56u + 30u * max_markers + 2u);
}

TEST(FrameCodec, RoundTripsRandomFramesBitExactly) {
  std::vector<std::byte> bytes;
  FrameMessage decoded;
  for (std::uint64_t seed = 0; seed < 200; ++seed) {
    test::Rng rng(seed);
    const std::size_t markers =
        seed < 10 ? seed : std::uniform_int_distribution<std::size_t>(0, 300)(rng);
    const bool with_sd = seed % 2 == 1;
    const FrameMessage frame = test::random_frame(rng, markers, with_sd);
    ASSERT_TRUE(encode(frame, bytes).ok()) << "seed " << seed;
    ASSERT_EQ(bytes.size(), encoded_frame_bytes(frame.stream.size(), markers, frame.has_sd()));
    ASSERT_TRUE(decode_frame_into(bytes, decoded).ok()) << "seed " << seed;
    ASSERT_EQ(decoded, frame) << "seed " << seed;

    const DecodeResult<Message> generic = decode(bytes);
    ASSERT_TRUE(generic.ok());
    ASSERT_EQ(std::get<FrameMessage>(*generic), frame);
  }
}

TEST(FrameCodec, EqualityIsBitwiseOnFloatingPoint) {
  FrameMessage a = test::example_frame();
  FrameMessage b = a;
  EXPECT_EQ(a, b);  // NaN positions compare equal to themselves
  b.positions_mm[6] = std::bit_cast<double>(std::uint64_t{0x7FF8'0000'0000'0001});
  EXPECT_NE(a, b);  // a different NaN payload is a different frame
  b = a;
  b.positions_mm[0] = -0.0;
  a.positions_mm[0] = 0.0;
  EXPECT_NE(a, b);
}

TEST(FrameCodec, HeaderFieldsAndFlagsAreWhereTheSpecSays) {
  FrameMessage frame = test::example_frame();
  frame.smoothed = true;
  std::vector<std::byte> bytes;
  ASSERT_TRUE(encode(frame, bytes).ok());
  EXPECT_EQ(std::to_integer<int>(bytes[6]), 1);     // type frame
  EXPECT_EQ(std::to_integer<int>(bytes[7]), 0x03);  // has_sd | smoothed
  frame.sd_mm.clear();
  frame.smoothed = false;
  ASSERT_TRUE(encode(frame, bytes).ok());
  EXPECT_EQ(std::to_integer<int>(bytes[7]), 0x00);
  EXPECT_EQ(bytes.size(), 158u);  // 24 + 56 + 72 + 3 states + 3 predictors
}

TEST(FrameCodec, ReusedBuffersDoNotReallocateOnceWarm) {
  test::Rng rng(7);
  const FrameMessage big = test::random_frame(rng, 300, true);
  std::vector<std::byte> bytes;
  FrameMessage decoded;
  ASSERT_TRUE(encode(big, bytes).ok());
  ASSERT_TRUE(decode_frame_into(bytes, decoded).ok());
  const std::byte* buffer = bytes.data();
  const double* positions = decoded.positions_mm.data();
  const MarkerState* states = decoded.states.data();
  const float* sd = decoded.sd_mm.data();
  for (std::size_t markers : {300, 120, 0, 299, 1}) {
    FrameMessage frame = test::random_frame(rng, markers, true);
    frame.stream = big.stream.substr(0, 1 + markers % big.stream.size());
    ASSERT_TRUE(encode(frame, bytes).ok());
    ASSERT_TRUE(decode_frame_into(bytes, decoded).ok());
    ASSERT_EQ(decoded, frame);
    EXPECT_EQ(bytes.data(), buffer);
    EXPECT_EQ(decoded.positions_mm.data(), positions);
    EXPECT_EQ(decoded.states.data(), states);
    if (decoded.has_sd()) {
      EXPECT_EQ(decoded.sd_mm.data(), sd);
    }
  }
}

TEST(FrameCodec, ReencodingOverLargerStaleBufferRewritesPadding) {
  // A buffer that held other bytes must not leak them into padding.
  std::vector<std::byte> bytes(200, std::byte{0xAB});
  FrameMessage frame = test::example_frame();  // "walk": 3 padding bytes after the name
  ASSERT_TRUE(encode(frame, bytes).ok());
  for (std::size_t i = 17; i < 24; ++i) EXPECT_EQ(std::to_integer<int>(bytes[i]), 0) << i;
  EXPECT_EQ(std::to_integer<int>(bytes[155]), 0);  // between states and sd
  FrameMessage decoded;
  EXPECT_TRUE(decode_frame_into(bytes, decoded).ok());
}

TEST(FrameCodec, EncoderRejectsInconsistentFrames) {
  std::vector<std::byte> bytes;
  FrameMessage frame = test::example_frame();
  frame.positions_mm.pop_back();
  EXPECT_EQ(encode(frame, bytes), EncodeStatus(EncodeError::size_mismatch));
  frame = test::example_frame();
  frame.sd_mm.push_back(1.0f);
  EXPECT_EQ(encode(frame, bytes), EncodeStatus(EncodeError::size_mismatch));
  frame = test::example_frame();
  frame.states.clear();
  frame.positions_mm.clear();  // sd left with 3 entries for 0 markers
  EXPECT_EQ(encode(frame, bytes), EncodeStatus(EncodeError::size_mismatch));
  frame = test::example_frame();
  frame.states[1] = static_cast<MarkerState>(8);
  EXPECT_EQ(encode(frame, bytes), EncodeStatus(EncodeError::bad_state));
  for (const char* name : {"", "has space", "slash/", "dollar$", "\xC3\xA9"}) {
    frame = test::example_frame();
    frame.stream = name;
    EXPECT_EQ(encode(frame, bytes), EncodeStatus(EncodeError::bad_name)) << name;
  }
  frame = test::example_frame();
  frame.stream = std::string(65, 'a');
  EXPECT_EQ(encode(frame, bytes), EncodeStatus(EncodeError::bad_name));
  frame.stream = std::string(64, 'a');
  EXPECT_TRUE(encode(frame, bytes).ok());

  frame = test::example_frame();
  EncodeOptions small;
  small.max_message_bytes = 171;  // the example is 172 bytes
  EXPECT_EQ(encode(frame, bytes, small), EncodeStatus(EncodeError::too_large));
  small.max_message_bytes = 172;
  EXPECT_TRUE(encode(frame, bytes, small).ok());
}

TEST(FrameCodec, DecodeIntoOtherTypeIsUnexpectedType) {
  test::Rng rng(3);
  const std::vector<std::byte> bytes = test::encode_or_die(test::random_end_of_stream(rng));
  FrameMessage frame;
  EXPECT_EQ(decode_frame_into(bytes, frame), DecodeStatus(DecodeError::unexpected_type));
}

}  // namespace
}  // namespace markerfill::protocol
