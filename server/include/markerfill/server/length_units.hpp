#pragma once

#include <optional>
#include <string_view>

namespace markerfill::server {

// Millimetres per length unit for the spellings a stream may declare ("mm", "cm", "m" and
// their long forms); std::nullopt for anything else. The engine works in millimetres.
[[nodiscard]] std::optional<double> millimetres_per_unit(std::string_view units);

}  // namespace markerfill::server
