#include "c3d_common.hpp"

#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <random>
#include <vector>

namespace markerfill::formats::detail {
namespace {

// VAX F-floating reference values (DEC VAX architecture handbook layout: sign bit 15, 8-bit
// exponent with bias 128, fraction with hidden bit 0.5): 1.0 is word 0x4080, 0.5 is 0x4000,
// -2.0 is 0xC100. 50.0 (0x4348) and 0.0833333 (0x3EAA 0xAAAB) are the POINT:RATE and
// POINT:SCALE of the DEC sample files.
TEST(VaxFloat, DecodesHandbookValues) {
  EXPECT_EQ(vax_float_to_double(0x4080, 0x0000), 1.0);
  EXPECT_EQ(vax_float_to_double(0x4000, 0x0000), 0.5);
  EXPECT_EQ(vax_float_to_double(0xC100, 0x0000), -2.0);
  EXPECT_EQ(vax_float_to_double(0x4348, 0x0000), 50.0);
  EXPECT_NEAR(vax_float_to_double(0x3EAA, 0xAAAB), 1.0 / 12.0, 1e-8);
  EXPECT_EQ(vax_float_to_double(0x0000, 0x1234), 0.0);           // exponent 0 = zero
  EXPECT_TRUE(std::isnan(vax_float_to_double(0x8000, 0x0000)));  // reserved operand
}

// A VAX F number equals the IEEE single with the same bit layout divided by 4 (bias 128 vs 127
// and hidden bit 0.5 vs 1), for every exponent where both are normal.
TEST(VaxFloat, MatchesIeeeRelationOverRandomBits) {
  std::mt19937 rng(7);
  for (int i = 0; i < 20000; ++i) {
    const std::uint32_t bits = rng();
    const std::uint32_t exponent = (bits >> 23) & 0xff;
    if (exponent < 3 || exponent == 255) {
      continue;
    }
    const double ieee = static_cast<double>(std::bit_cast<float>(bits));
    const double vax = vax_float_to_double(static_cast<std::uint16_t>(bits >> 16),
                                           static_cast<std::uint16_t>(bits & 0xffff));
    EXPECT_EQ(vax, ieee / 4.0) << std::hex << bits;
  }
}

TEST(C3dDecoder, ReadsEachProcessorEncoding) {
  const std::vector<std::uint8_t> bytes = {0x34, 0x12, 0x00, 0x00, 0x80, 0x3F};
  EXPECT_EQ(C3dDecoder(bytes, C3dProcessor::intel).u16(0), 0x1234);
  EXPECT_EQ(C3dDecoder(bytes, C3dProcessor::dec).u16(0), 0x1234);
  EXPECT_EQ(C3dDecoder(bytes, C3dProcessor::mips).u16(0), 0x3412);
  EXPECT_EQ(C3dDecoder(bytes, C3dProcessor::intel).f32(2), 1.0);  // 0x3F800000 LE
  const std::vector<std::uint8_t> big = {0x3F, 0x80, 0x00, 0x00};
  EXPECT_EQ(C3dDecoder(big, C3dProcessor::mips).f32(0), 1.0);
  const std::vector<std::uint8_t> dec = {0x80, 0x40, 0x00, 0x00};  // VAX 1.0
  EXPECT_EQ(C3dDecoder(dec, C3dProcessor::dec).f32(0), 1.0);
  EXPECT_EQ(C3dDecoder(bytes, C3dProcessor::intel).i16(4), 0x3F80);
  EXPECT_TRUE(C3dDecoder(bytes, C3dProcessor::intel).has(4, 2));
  EXPECT_FALSE(C3dDecoder(bytes, C3dProcessor::intel).has(5, 2));
  EXPECT_FALSE(C3dDecoder(bytes, C3dProcessor::intel).has(7, 0));
}

// Builds a parameter section by hand: preamble, group POINT (id 1), parameters.
class SectionBuilder {
 public:
  SectionBuilder() : bytes_{1, 0x50, 1, 84} {}

  void group(std::int8_t id, const std::string& name) {
    entry(name, static_cast<std::int8_t>(-id), {0});
  }
  void parameter(std::int8_t group, const std::string& name, std::int8_t type,
                 std::vector<std::uint8_t> dims, std::vector<std::uint8_t> data,
                 bool with_description_byte = true) {
    std::vector<std::uint8_t> body{static_cast<std::uint8_t>(type),
                                   static_cast<std::uint8_t>(dims.size())};
    body.insert(body.end(), dims.begin(), dims.end());
    body.insert(body.end(), data.begin(), data.end());
    if (with_description_byte) {
      body.push_back(0);
    }
    entry(name, group, body);
  }
  std::vector<std::uint8_t> finish() {
    bytes_.push_back(0);
    bytes_.push_back(0);
    return bytes_;
  }

 private:
  void entry(const std::string& name, std::int8_t id, const std::vector<std::uint8_t>& body) {
    bytes_.push_back(static_cast<std::uint8_t>(name.size()));
    bytes_.push_back(static_cast<std::uint8_t>(id));
    bytes_.insert(bytes_.end(), name.begin(), name.end());
    const std::size_t offset = 2 + body.size();
    bytes_.push_back(static_cast<std::uint8_t>(offset & 0xff));
    bytes_.push_back(static_cast<std::uint8_t>(offset >> 8));
    bytes_.insert(bytes_.end(), body.begin(), body.end());
  }
  std::vector<std::uint8_t> bytes_;
};

TEST(C3dParameters, LooksUpByGroupAndNameIgnoringCase) {
  SectionBuilder builder;
  builder.parameter(1, "USED", 2, {}, {3, 0});  // parameter before its group is allowed
  builder.group(1, "POINT");
  builder.parameter(1, "RATE", 4, {}, {0x00, 0x00, 0x48, 0x42});  // 50.0f LE
  builder.parameter(1, "LABELS", -1, {4, 2}, {'L', 'A', 'S', 'I', 'R', ' ', ' ', ' '});
  builder.parameter(1, "FRAMES", 2, {}, {0x40, 0x9C});  // 40000 as an unsigned word
  const std::vector<std::uint8_t> bytes = builder.finish();
  const C3dDecoder decoder(bytes, C3dProcessor::intel);
  Result<C3dParameters> parsed = C3dParameters::parse(decoder, 0, "t.c3d");
  ASSERT_TRUE(parsed.ok()) << parsed.error().message;
  const C3dParameters& parameters = parsed.value();
  EXPECT_EQ(parameters.all().size(), 4U);
  const C3dParameter* used = parameters.find("point", "used");
  ASSERT_NE(used, nullptr);
  EXPECT_EQ(parameters.number(*used), 3.0);
  EXPECT_EQ(parameters.number(*parameters.find("POINT", "RATE")), 50.0);
  EXPECT_EQ(parameters.strings(*parameters.find("POINT", "LABELS")),
            (std::vector<std::string>{"LASI", "R"}));
  const C3dParameter* frames = parameters.find("POINT", "FRAMES");
  EXPECT_EQ(parameters.number(*frames), 40000.0 - 65536.0);
  EXPECT_EQ(parameters.unsigned_number(*frames), 40000.0);
  EXPECT_EQ(parameters.find("ANALOG", "USED"), nullptr);
  EXPECT_FALSE(parameters.number(*used, 1).has_value());
}

TEST(C3dParameters, FollowsOffsetsWhenTheDescriptionByteIsMissing) {
  SectionBuilder builder;
  builder.group(1, "POINT");
  builder.parameter(1, "LABELS", -1, {2, 2}, {'A', '1', 'B', '2'}, false);
  builder.parameter(1, "USED", 2, {}, {2, 0});
  const std::vector<std::uint8_t> bytes = builder.finish();
  Result<C3dParameters> parsed =
      C3dParameters::parse(C3dDecoder(bytes, C3dProcessor::intel), 0, "t.c3d");
  ASSERT_TRUE(parsed.ok()) << parsed.error().message;
  EXPECT_EQ(parsed->strings(*parsed->find("POINT", "LABELS")),
            (std::vector<std::string>{"A1", "B2"}));
  ASSERT_NE(parsed->find("POINT", "USED"), nullptr);
  EXPECT_EQ(parsed->number(*parsed->find("POINT", "USED")), 2.0);
}

TEST(C3dParameters, RejectsCorruptEntries) {
  {
    SectionBuilder builder;
    builder.group(1, "POINT");
    builder.parameter(1, "BAD", 3, {}, {0, 0, 0});  // type 3 does not exist
    const std::vector<std::uint8_t> bytes = builder.finish();
    Result<C3dParameters> parsed =
        C3dParameters::parse(C3dDecoder(bytes, C3dProcessor::intel), 0, "t.c3d");
    ASSERT_FALSE(parsed.ok());
    EXPECT_NE(parsed.error().message.find("type 3"), std::string::npos);
  }
  {
    SectionBuilder builder;
    builder.group(1, "POINT");
    builder.parameter(1, "BIG", -1, {200, 200}, {'x'});  // data runs past the end
    std::vector<std::uint8_t> bytes = builder.finish();
    Result<C3dParameters> parsed =
        C3dParameters::parse(C3dDecoder(bytes, C3dProcessor::intel), 0, "t.c3d");
    ASSERT_FALSE(parsed.ok());
    EXPECT_EQ(parsed.error().message.rfind("t.c3d: truncated parameter section", 0), 0U)
        << parsed.error().message;
  }
  {
    std::vector<std::uint8_t> bytes = {1,   0x50, 1,   84,  5,    0xFF, 'P',
                                       'O', 'I',  'N', 'T', 0xFE, 0xFF};
    Result<C3dParameters> parsed =
        C3dParameters::parse(C3dDecoder(bytes, C3dProcessor::intel), 0, "t.c3d");
    ASSERT_FALSE(parsed.ok());  // negative offset
    EXPECT_NE(parsed.error().message.find("offset"), std::string::npos);
  }
}

TEST(C3dParameters, HandlesZeroSizedArrays) {
  SectionBuilder builder;
  builder.group(1, "POINT");
  builder.parameter(1, "DESCRIPTIONS", -1, {0, 0}, {});
  builder.parameter(1, "MOVIE_DELAY", 4, {0}, {});
  const std::vector<std::uint8_t> bytes = builder.finish();
  Result<C3dParameters> parsed =
      C3dParameters::parse(C3dDecoder(bytes, C3dProcessor::intel), 0, "t.c3d");
  ASSERT_TRUE(parsed.ok());
  EXPECT_TRUE(parsed->strings(*parsed->find("POINT", "DESCRIPTIONS")).empty());
  EXPECT_FALSE(parsed->number(*parsed->find("POINT", "MOVIE_DELAY")).has_value());
}

TEST(LittleEndianWriters, ProduceIntelBytes) {
  std::vector<std::uint8_t> out;
  put_u16_le(out, 0x1234);
  put_f32_le(out, 1.0F);
  put_u8(out, 9);
  EXPECT_EQ(out, (std::vector<std::uint8_t>{0x34, 0x12, 0x00, 0x00, 0x80, 0x3F, 9}));
  set_u16_le(out, 0, 0xBEEF);
  set_f32_le(out, 2, -2.0F);
  EXPECT_EQ(out, (std::vector<std::uint8_t>{0xEF, 0xBE, 0x00, 0x00, 0x00, 0xC0, 9}));
}

TEST(C3dEncoder, IsTheInverseOfTheDecoderForEachProcessor) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> mantissa(-1.0F, 1.0F);
  std::uniform_int_distribution<int> exponent(-30, 30);
  std::uniform_int_distribution<int> word(-32768, 32767);
  for (C3dProcessor processor : {C3dProcessor::intel, C3dProcessor::dec, C3dProcessor::mips}) {
    const C3dEncoder encoder(processor);
    std::vector<std::uint8_t> bytes(6);
    const C3dDecoder decoder(bytes, processor);
    for (int i = 0; i < 2000; ++i) {
      const float value = i == 0 ? 0.0F : std::ldexp(mantissa(rng), exponent(rng));
      const auto integer = static_cast<std::int16_t>(word(rng));
      encoder.f32(bytes, 0, value);
      encoder.i16(bytes, 4, integer);
      ASSERT_EQ(decoder.f32(0), static_cast<double>(value)) << processor_name(processor);
      ASSERT_EQ(decoder.i16(4), integer) << processor_name(processor);
    }
  }
  // The byte orders themselves.
  std::vector<std::uint8_t> bytes(4);
  C3dEncoder(C3dProcessor::intel).f32(bytes, 0, 1.0F);
  EXPECT_EQ(bytes, (std::vector<std::uint8_t>{0x00, 0x00, 0x80, 0x3f}));
  C3dEncoder(C3dProcessor::mips).f32(bytes, 0, 1.0F);
  EXPECT_EQ(bytes, (std::vector<std::uint8_t>{0x3f, 0x80, 0x00, 0x00}));
  C3dEncoder(C3dProcessor::dec).f32(bytes, 0, 1.0F);  // VAX F 1.0 = 0x4080 0x0000
  EXPECT_EQ(bytes, (std::vector<std::uint8_t>{0x80, 0x40, 0x00, 0x00}));
  C3dEncoder(C3dProcessor::mips).i16(bytes, 0, -2);
  EXPECT_EQ(bytes[0], 0xff);
  EXPECT_EQ(bytes[1], 0xfe);
}

}  // namespace
}  // namespace markerfill::formats::detail
