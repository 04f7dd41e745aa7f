// The Frame example documented byte by byte in protocol/README.md.

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>
#include <string>

#include "markerfill/protocol/codec.hpp"
#include "test_support.hpp"

namespace markerfill::protocol {
namespace {

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// The annotated hex between the golden markers of the README, without the code fence lines.
std::string readme_example_hex() {
  const std::string readme = read_text(MARKERFILL_PROTOCOL_README);
  const std::string begin = "<!-- golden:example-frame:begin -->";
  const std::string end = "<!-- golden:example-frame:end -->";
  const std::size_t b = readme.find(begin);
  const std::size_t e = readme.find(end);
  if (b == std::string::npos || e == std::string::npos || e < b) return {};
  std::istringstream block(readme.substr(b + begin.size(), e - b - begin.size()));
  std::string hex;
  for (std::string line; std::getline(block, line);) {
    if (!line.starts_with("```")) hex += line + "\n";
  }
  return hex;
}

TEST(GoldenExample, EncoderMatchesTheFixtureByteForByte) {
  const std::string text =
      read_text(std::string(MARKERFILL_PROTOCOL_TEST_DATA_DIR) + "/example_frame.hex");
  std::vector<std::byte> expected;
  ASSERT_FALSE(text.empty());
  ASSERT_TRUE(test::parse_hex(text, expected));
  std::vector<std::byte> bytes;
  ASSERT_TRUE(encode(test::example_frame(), bytes).ok());
  EXPECT_EQ(test::to_hex(bytes), test::to_hex(expected));
}

TEST(GoldenExample, ReadmeHexMatchesTheEncoder) {
  const std::string hex = readme_example_hex();
  ASSERT_FALSE(hex.empty()) << "golden markers missing from " << MARKERFILL_PROTOCOL_README;
  std::vector<std::byte> documented;
  ASSERT_TRUE(test::parse_hex(hex, documented));
  std::vector<std::byte> bytes;
  ASSERT_TRUE(encode(test::example_frame(), bytes).ok());
  EXPECT_EQ(test::to_hex(bytes), test::to_hex(documented));
}

TEST(GoldenExample, HandCheckedFieldsDecode) {
  // Values worked out by hand in the README, independently of the encoder.
  const std::vector<std::byte> bytes = test::encode_or_die(test::example_frame());
  ASSERT_EQ(bytes.size(), 172u);
  const auto byte = [&](std::size_t i) { return std::to_integer<int>(bytes[i]); };
  EXPECT_EQ(byte(8), 172);    // total length 0x000000AC
  EXPECT_EQ(byte(12), 4);     // "walk"
  EXPECT_EQ(byte(24), 0xEF);  // session id 0x0123456789ABCDEF, little-endian
  EXPECT_EQ(byte(31), 0x01);
  EXPECT_EQ(byte(32), 42);  // sequence
  // 100.0 = 0x4059000000000000, the first position at offset 80.
  EXPECT_EQ(byte(86), 0x59);
  EXPECT_EQ(byte(87), 0x40);
  // -250.5 = 0xC06F500000000000.
  EXPECT_EQ(byte(93), 0x50);
  EXPECT_EQ(byte(94), 0x6F);
  EXPECT_EQ(byte(95), 0xC0);
  // Quiet NaN 0x7FF8000000000000 for the unfillable marker.
  EXPECT_EQ(byte(134), 0xF8);
  EXPECT_EQ(byte(135), 0x7F);
  EXPECT_EQ(byte(4), 2);  // protocol version 2
  // States at 152..154, predictors 155..157, padding 158..159, sd 160..171: 1.5f = 0x3FC00000.
  EXPECT_EQ(byte(152), 1);
  EXPECT_EQ(byte(153), 3);
  EXPECT_EQ(byte(154), 5);
  EXPECT_EQ(byte(155), 0);
  EXPECT_EQ(byte(156), 3);  // subspace | relational
  EXPECT_EQ(byte(157), 0);
  EXPECT_EQ(byte(158), 0);
  EXPECT_EQ(byte(159), 0);
  EXPECT_EQ(byte(166), 0xC0);
  EXPECT_EQ(byte(167), 0x3F);

  FrameMessage frame;
  ASSERT_TRUE(decode_frame_into(bytes, frame).ok());
  EXPECT_EQ(frame.positions_mm[4], -240.0);
  EXPECT_EQ(frame.sd_mm[1], 1.5f);
  EXPECT_EQ(frame.predictors, (std::vector<std::uint8_t>{0, 3, 0}));
  EXPECT_TRUE(std::isnan(frame.sd_mm[0]) && std::isnan(frame.sd_mm[2]));
  EXPECT_EQ(frame.receive_time_ns - frame.capture_time_ns, 250'000);
}

}  // namespace
}  // namespace markerfill::protocol
