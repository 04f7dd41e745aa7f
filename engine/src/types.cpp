#include "markerfill/engine/types.hpp"

#include <array>
#include <cctype>
#include <utility>

namespace markerfill::engine {

const char* to_string(SampleState state) {
  switch (state) {
    case SampleState::observed:
      return "observed";
    case SampleState::filled:
      return "filled";
    case SampleState::coasted:
      return "coasted";
    case SampleState::unfillable:
      return "unfillable";
    case SampleState::missing:
      return "missing";
  }
  return "unknown";
}

namespace {

constexpr std::array<std::pair<std::uint8_t, const char*>, 5> predictor_table{{
    {predictor_subspace, "subspace"},
    {predictor_relational, "relational"},
    {predictor_spline, "spline"},
    {predictor_local, "local"},
    {predictor_exemplar, "exemplar"},
}};

bool same_name(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (std::tolower(static_cast<unsigned char>(a[i])) !=
        std::tolower(static_cast<unsigned char>(b[i]))) {
      return false;
    }
  }
  return true;
}

}  // namespace

std::string predictor_names(std::uint8_t bits) {
  std::string out;
  for (const auto& [bit, name] : predictor_table) {
    if ((bits & bit) == 0) continue;
    if (!out.empty()) out += '+';
    out += name;
  }
  return out;
}

std::optional<std::uint8_t> parse_predictor_names(std::string_view text) {
  std::uint8_t bits = predictor_none;
  while (!text.empty()) {
    const std::size_t plus = text.find('+');
    const std::string_view item = text.substr(0, plus);
    bool known = false;
    for (const auto& [bit, name] : predictor_table) {
      if (same_name(item, name)) {
        bits = static_cast<std::uint8_t>(bits | bit);
        known = true;
      }
    }
    if (!known) return std::nullopt;
    if (plus == std::string_view::npos) break;
    text.remove_prefix(plus + 1);
    if (text.empty()) return std::nullopt;
  }
  return bits;
}

}  // namespace markerfill::engine
