#pragma once

// Helpers shared by the text readers and writers (TRC, CSV). Internal to markerfill_formats.

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace markerfill::formats::detail {

// Walks a text buffer line by line. Accepts "\n", "\r\n" and lone "\r" line ends; the returned
// line never contains them. Line numbers are 1-based.
class LineReader {
 public:
  // `lines_before`: line number of the line before the text's first (for a piece of a file).
  explicit LineReader(std::string_view text, std::size_t lines_before = 0);

  // False at the end of the text (a final line break does not start another line).
  bool next(std::string_view& line);
  [[nodiscard]] std::size_t line_number() const { return line_number_; }
  // Offset in the text of the next line.
  [[nodiscard]] std::size_t position() const { return pos_; }

 private:
  std::string_view text_;
  std::size_t pos_ = 0;
  std::size_t line_number_ = 0;
};

// Number of lines LineReader would return.
std::size_t count_lines(std::string_view text);

// Without leading / trailing spaces, tabs, carriage returns and NULs.
std::string_view trim(std::string_view text);
bool is_blank(std::string_view text);

// Fields between separators; an empty line gives one empty field.
void split(std::string_view line, char separator, std::vector<std::string_view>& fields);
// Runs of spaces / tabs separate; no empty fields.
void split_whitespace(std::string_view line, std::vector<std::string_view>& fields);

bool iequals(std::string_view a, std::string_view b);
bool iends_with(std::string_view text, std::string_view suffix);

// "nan", "-nan", "+nan" in any letter case, with or without a "(payload)".
bool is_nan_token(std::string_view token);

// The whole (trimmed) token as a number; accepts a leading '+'. std::nullopt for anything else,
// including an empty token. "inf" parses to infinity; "nan" tokens parse to NaN.
std::optional<double> parse_double(std::string_view token);
// An integer written as digits (optionally signed) or as an integral decimal ("12.0").
std::optional<std::int64_t> parse_integer(std::string_view token);

enum class CoordinateField { value, missing, invalid };
// Empty or NaN → missing (out = NaN); a number → value; anything else → invalid.
CoordinateField parse_coordinate(std::string_view field, double& out);

// Shortest decimal text that reads back to exactly `value` ("NaN", "inf", "-inf" for
// non-finite values).
void append_double(std::string& out, double value);
void append_integer(std::string& out, std::int64_t value);

// Name for the marker with 0-based `index` when a file gives none: "M1", "M2", ...
std::string default_marker_label(std::size_t index);

// Shortened, printable copy of a field for error messages.
std::string quote_field(std::string_view field);

}  // namespace markerfill::formats::detail
