#include "text_fields.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <system_error>

namespace markerfill::formats::detail {

LineReader::LineReader(std::string_view text, std::size_t lines_before)
    : text_(text), line_number_(lines_before) {}

bool LineReader::next(std::string_view& line) {
  if (pos_ >= text_.size()) {
    return false;
  }
  const std::size_t start = pos_;
  std::size_t end = start;
  while (end < text_.size() && text_[end] != '\n' && text_[end] != '\r') {
    ++end;
  }
  line = text_.substr(start, end - start);
  if (end < text_.size()) {
    pos_ = end + 1;
    if (text_[end] == '\r' && pos_ < text_.size() && text_[pos_] == '\n') {
      ++pos_;
    }
  } else {
    pos_ = end;
  }
  ++line_number_;
  return true;
}

std::size_t count_lines(std::string_view text) {
  // Line feeds (a vectorised count), then carriage returns not followed by one (old Mac line
  // ends; most files have none, and a CRLF file costs one search per line).
  auto count = static_cast<std::size_t>(std::count(text.begin(), text.end(), '\n'));
  for (std::size_t i = text.find('\r'); i != std::string_view::npos; i = text.find('\r', i + 1)) {
    if (i + 1 == text.size() || text[i + 1] != '\n') ++count;
  }
  const char last = text.empty() ? '\n' : text.back();
  return count + ((last == '\n' || last == '\r') ? 0 : 1);
}

namespace {

bool is_trim_char(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\0';
}

char lower(char c) {
  return (c >= 'A' && c <= 'Z') ? static_cast<char>(c - 'A' + 'a') : c;
}

}  // namespace

std::string_view trim(std::string_view text) {
  std::size_t begin = 0;
  std::size_t end = text.size();
  while (begin < end && is_trim_char(text[begin])) {
    ++begin;
  }
  while (end > begin && is_trim_char(text[end - 1])) {
    --end;
  }
  return text.substr(begin, end - begin);
}

bool is_blank(std::string_view text) {
  return trim(text).empty();
}

void split(std::string_view line, char separator, std::vector<std::string_view>& fields) {
  fields.clear();
  std::size_t start = 0;
  while (true) {
    const std::size_t end = line.find(separator, start);
    if (end == std::string_view::npos) {
      fields.push_back(line.substr(start));
      return;
    }
    fields.push_back(line.substr(start, end - start));
    start = end + 1;
  }
}

void split_whitespace(std::string_view line, std::vector<std::string_view>& fields) {
  fields.clear();
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && is_trim_char(line[i])) {
      ++i;
    }
    const std::size_t start = i;
    while (i < line.size() && !is_trim_char(line[i])) {
      ++i;
    }
    if (i > start) {
      fields.push_back(line.substr(start, i - start));
    }
  }
}

bool iequals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) {
    return false;
  }
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (lower(a[i]) != lower(b[i])) {
      return false;
    }
  }
  return true;
}

bool iends_with(std::string_view text, std::string_view suffix) {
  return text.size() >= suffix.size() && iequals(text.substr(text.size() - suffix.size()), suffix);
}

bool is_nan_token(std::string_view token) {
  token = trim(token);
  if (!token.empty() && (token.front() == '-' || token.front() == '+')) {
    token.remove_prefix(1);
  }
  if (token.size() < 3 || !iequals(token.substr(0, 3), "nan")) {
    return false;
  }
  token.remove_prefix(3);
  return token.empty() || (token.front() == '(' && token.back() == ')');
}

std::optional<double> parse_double(std::string_view token) {
  token = trim(token);
  if (token.empty()) {
    return std::nullopt;
  }
  if (is_nan_token(token)) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  bool negative = false;
  if (token.front() == '+' || token.front() == '-') {
    negative = token.front() == '-';
    token.remove_prefix(1);
    // from_chars takes no sign of its own here, so "+-1" or "--1" stay invalid.
    if (token.empty() || token.front() == '+' || token.front() == '-') {
      return std::nullopt;
    }
  }
  double value = 0.0;
  const char* first = token.data();
  const char* last = token.data() + token.size();
  const std::from_chars_result result = std::from_chars(first, last, value);
  if (result.ec == std::errc::result_out_of_range) {
    // Overflow or underflow: from_chars leaves `value` alone; classify by the exponent sign.
    const bool underflow = token.find_first_of("eE") != std::string_view::npos &&
                           token.find("-", token.find_first_of("eE")) != std::string_view::npos;
    if (result.ptr != last) {
      return std::nullopt;
    }
    value = underflow ? 0.0 : std::numeric_limits<double>::infinity();
  } else if (result.ec != std::errc() || result.ptr != last) {
    return std::nullopt;
  }
  return negative ? -value : value;
}

std::optional<std::int64_t> parse_integer(std::string_view token) {
  token = trim(token);
  if (token.empty()) {
    return std::nullopt;
  }
  std::string_view digits = token;
  if (digits.front() == '+') {
    digits.remove_prefix(1);
  }
  std::int64_t value = 0;
  const std::from_chars_result result =
      std::from_chars(digits.data(), digits.data() + digits.size(), value);
  if (result.ec == std::errc() && result.ptr == digits.data() + digits.size()) {
    return value;
  }
  const std::optional<double> real = parse_double(token);
  // 2^62 keeps the conversion below exact and far from overflow.
  if (real && std::isfinite(*real) && std::abs(*real) < 4.6e18 && std::floor(*real) == *real) {
    return static_cast<std::int64_t>(*real);
  }
  return std::nullopt;
}

CoordinateField parse_coordinate(std::string_view field, double& out) {
  // Fast path for the common case, an unpadded decimal number.
  if (!field.empty()) {
    const char c = field.front();
    if ((c >= '0' && c <= '9') || c == '-' || c == '.') {
      const char* last = field.data() + field.size();
      const std::from_chars_result result = std::from_chars(field.data(), last, out);
      if (result.ec == std::errc() && result.ptr == last) {
        return std::isnan(out) ? CoordinateField::missing : CoordinateField::value;
      }
    }
  }
  const std::string_view token = trim(field);
  if (token.empty() || is_nan_token(token)) {
    out = std::numeric_limits<double>::quiet_NaN();
    return CoordinateField::missing;
  }
  const std::optional<double> value = parse_double(token);
  if (!value) {
    out = std::numeric_limits<double>::quiet_NaN();
    return CoordinateField::invalid;
  }
  out = *value;
  return CoordinateField::value;
}

void append_double(std::string& out, double value) {
  if (std::isnan(value)) {
    out += "NaN";
    return;
  }
  if (std::isinf(value)) {
    out += value > 0 ? "inf" : "-inf";
    return;
  }
  char buffer[32];
  const std::to_chars_result result = std::to_chars(buffer, buffer + sizeof buffer, value);
  out.append(buffer, result.ptr);
}

void append_integer(std::string& out, std::int64_t value) {
  char buffer[24];
  const std::to_chars_result result = std::to_chars(buffer, buffer + sizeof buffer, value);
  out.append(buffer, result.ptr);
}

std::string default_marker_label(std::size_t index) {
  // Built piecewise: GCC 12 reports a bogus -Wrestrict for "M" + std::to_string(...).
  std::string label = "M";
  label += std::to_string(index + 1);
  return label;
}

std::string quote_field(std::string_view field) {
  constexpr std::size_t kMaxShown = 40;
  std::string out = "'";
  for (std::size_t i = 0; i < field.size() && i < kMaxShown; ++i) {
    const auto c = static_cast<unsigned char>(field[i]);
    out.push_back(c >= 0x20 && c < 0x7f ? static_cast<char>(c) : '?');
  }
  if (field.size() > kMaxShown) {
    out += "...";
  }
  out += "'";
  return out;
}

}  // namespace markerfill::formats::detail
