#include "markerfill/server/length_units.hpp"

#include <array>
#include <utility>

namespace markerfill::server {

std::optional<double> millimetres_per_unit(std::string_view units) {
  static constexpr std::array<std::pair<std::string_view, double>, 9> table{{
      {"mm", 1.0},
      {"millimeter", 1.0},
      {"millimeters", 1.0},
      {"cm", 10.0},
      {"centimeter", 10.0},
      {"centimeters", 10.0},
      {"m", 1000.0},
      {"meter", 1000.0},
      {"meters", 1000.0},
  }};
  for (const auto& [name, factor] : table) {
    if (units == name) return factor;
  }
  return std::nullopt;
}

}  // namespace markerfill::server
