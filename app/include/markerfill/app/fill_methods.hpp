#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "markerfill/engine/offline_filler.hpp"

namespace markerfill::app {

// The offline fill methods `fill --method` / Python `method=` accept, the one table of their
// names: subspace, relational, exemplar, fused (the default).
inline constexpr const char* default_fill_method = "fused";

[[nodiscard]] const std::vector<std::string>& fill_method_names();

// The engine's method of that name, std::nullopt for a name not in the table.
[[nodiscard]] std::optional<engine::FillMethod> fill_method_from_name(std::string_view name);

// "subspace, relational, exemplar or fused", for messages.
[[nodiscard]] std::string fill_method_choices();

}  // namespace markerfill::app
