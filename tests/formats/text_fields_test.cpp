#include "text_fields.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

namespace markerfill::formats::detail {
namespace {

std::vector<std::string> all_lines(std::string_view text) {
  LineReader reader(text);
  std::vector<std::string> out;
  std::string_view line;
  while (reader.next(line)) {
    out.emplace_back(line);
  }
  return out;
}

TEST(LineReader, HandlesEveryLineEnding) {
  EXPECT_EQ(all_lines("a\nb\r\nc\rd"), (std::vector<std::string>{"a", "b", "c", "d"}));
  EXPECT_EQ(all_lines("a\n\nb\n"), (std::vector<std::string>{"a", "", "b"}));
  EXPECT_EQ(all_lines("\r\n"), (std::vector<std::string>{""}));
  EXPECT_TRUE(all_lines("").empty());
  EXPECT_EQ(count_lines("x\r\ny\r\n"), 2U);
}

// Law: count_lines is the number of lines LineReader returns, for any mix of line ends.
TEST(LineReader, CountLinesAgreesWithTheReader) {
  std::mt19937 rng(5);
  const char alphabet[] = {'a', ',', '\n', '\r', ' '};
  for (int trial = 0; trial < 2000; ++trial) {
    std::string text(static_cast<std::size_t>(rng() % 40), 'a');
    for (char& c : text) c = alphabet[rng() % sizeof alphabet];
    ASSERT_EQ(count_lines(text), all_lines(text).size())
        << "text: " << testing::PrintToString(text);
  }
}

TEST(LineReader, CountsLinesFromOne) {
  LineReader reader("a\nb\n");
  std::string_view line;
  ASSERT_TRUE(reader.next(line));
  EXPECT_EQ(reader.line_number(), 1U);
  ASSERT_TRUE(reader.next(line));
  EXPECT_EQ(reader.line_number(), 2U);
  EXPECT_FALSE(reader.next(line));
}

TEST(Split, KeepsEmptyFields) {
  std::vector<std::string_view> fields;
  split("a\t\tb\t", '\t', fields);
  EXPECT_EQ(fields, (std::vector<std::string_view>{"a", "", "b", ""}));
  split("", ',', fields);
  EXPECT_EQ(fields, (std::vector<std::string_view>{""}));
  split_whitespace("  100.0\t\t  100.0\t\t    238 mm ", fields);
  EXPECT_EQ(fields, (std::vector<std::string_view>{"100.0", "100.0", "238", "mm"}));
}

TEST(Trim, RemovesSpacesTabsCarriageReturnsAndNuls) {
  EXPECT_EQ(trim(" \tab c\r"), "ab c");
  EXPECT_EQ(trim(std::string_view("m\0\0", 3)), "m");
  EXPECT_TRUE(is_blank(" \t\r"));
  EXPECT_FALSE(is_blank(" x "));
}

TEST(CaseInsensitive, ComparesAsciiLetters) {
  EXPECT_TRUE(iequals("PathFileType", "pathfiletype"));
  EXPECT_FALSE(iequals("abc", "abd"));
  EXPECT_TRUE(iends_with("LASI_X", "_x"));
  EXPECT_FALSE(iends_with("x", "_x"));
}

TEST(NanToken, AcceptsEverySpelling) {
  for (const char* token : {"nan", "NaN", "NAN", "-nan", "+nan", " nan ", "nan(0x7ff)"}) {
    EXPECT_TRUE(is_nan_token(token)) << token;
  }
  for (const char* token : {"", "na", "nanx", "1", "inf", "n an"}) {
    EXPECT_FALSE(is_nan_token(token)) << token;
  }
}

TEST(ParseDouble, ParsesWholeTokensOnly) {
  EXPECT_EQ(parse_double("1.5"), 1.5);
  EXPECT_EQ(parse_double(" -2.25e3 "), -2250.0);
  EXPECT_EQ(parse_double("+7"), 7.0);
  EXPECT_EQ(parse_double(".5"), 0.5);
  EXPECT_TRUE(std::isnan(*parse_double("NaN")));
  EXPECT_TRUE(std::isinf(*parse_double("inf")));
  EXPECT_TRUE(std::isinf(*parse_double("1e999")));
  EXPECT_EQ(parse_double("1e-999"), 0.0);
  for (const char* bad : {"", " ", "1.2.3", "12abc", "--1", "+-1", "0x10", "1,5", "e5"}) {
    EXPECT_FALSE(parse_double(bad).has_value()) << bad;
  }
}

TEST(ParseInteger, AcceptsIntegralDecimals) {
  EXPECT_EQ(parse_integer("788"), 788);
  EXPECT_EQ(parse_integer("   238"), 238);
  EXPECT_EQ(parse_integer("+3"), 3);
  EXPECT_EQ(parse_integer("-12"), -12);
  EXPECT_EQ(parse_integer("100.0"), 100);
  EXPECT_FALSE(parse_integer("1.5").has_value());
  EXPECT_FALSE(parse_integer("nan").has_value());
  EXPECT_FALSE(parse_integer("1e30").has_value());
  EXPECT_FALSE(parse_integer("").has_value());
}

TEST(ParseCoordinate, ClassifiesFields) {
  double value = 0.0;
  EXPECT_EQ(parse_coordinate("12.5", value), CoordinateField::value);
  EXPECT_EQ(value, 12.5);
  EXPECT_EQ(parse_coordinate("", value), CoordinateField::missing);
  EXPECT_TRUE(std::isnan(value));
  EXPECT_EQ(parse_coordinate(" NaN ", value), CoordinateField::missing);
  EXPECT_EQ(parse_coordinate("abc", value), CoordinateField::invalid);
}

TEST(AppendDouble, RoundTripsExactlyOverManyRandomValues) {
  std::mt19937_64 rng(20240611);
  std::uniform_int_distribution<std::uint64_t> bits;
  int checked = 0;
  for (int i = 0; i < 20000; ++i) {
    const double value = std::bit_cast<double>(bits(rng));
    if (!std::isfinite(value)) {
      continue;
    }
    std::string text;
    append_double(text, value);
    const std::optional<double> back = parse_double(text);
    ASSERT_TRUE(back.has_value()) << text;
    EXPECT_EQ(std::bit_cast<std::uint64_t>(*back), std::bit_cast<std::uint64_t>(value)) << text;
    ++checked;
  }
  EXPECT_GT(checked, 19000);
}

TEST(AppendDouble, WritesShortTextForShortNumbers) {
  std::string text;
  append_double(text, 0.1);
  text += ' ';
  append_double(text, -1234.5);
  text += ' ';
  append_double(text, std::numeric_limits<double>::quiet_NaN());
  text += ' ';
  append_integer(text, -42);
  EXPECT_EQ(text, "0.1 -1234.5 NaN -42");
}

TEST(DefaultMarkerLabel, CountsFromOne) {
  EXPECT_EQ(default_marker_label(0), "M1");
  EXPECT_EQ(default_marker_label(38), "M39");
}

TEST(QuoteField, ShortensAndMasksUnprintableBytes) {
  EXPECT_EQ(quote_field("ab\x01"), "'ab?'");
  EXPECT_EQ(quote_field(std::string(50, 'x')), "'" + std::string(40, 'x') + "...'");
}

}  // namespace
}  // namespace markerfill::formats::detail
