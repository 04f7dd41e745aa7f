#pragma once

#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>

namespace markerfill::server {

// Reads what a StreamingFiller reports about its refit schedule when the engine provides it
// (late_swaps(): swaps that landed after their scheduled frame because the fit was not done;
// model_schedule(): which model version served which frames), so the status can say when the
// daemon departed from the frame-count schedule of `fill --lag`. Engines without these give
// std::nullopt / an empty array.
template <class Filler>
[[nodiscard]] std::optional<std::int64_t> late_swaps_of(const Filler& filler) {
  if constexpr (requires { filler.late_swaps(); }) {
    return static_cast<std::int64_t>(filler.late_swaps());
  } else {
    return std::nullopt;
  }
}

// The newest `most` entries, [{"version", "first_frame", "snapshot_frame"}, ...] in schedule
// order (a status must stay small however long the stream runs).
template <class Filler>
[[nodiscard]] nlohmann::json model_schedule_of(const Filler& filler, std::size_t most) {
  nlohmann::json out = nlohmann::json::array();
  if constexpr (requires { filler.model_schedule(); }) {
    const auto& schedule = filler.model_schedule();
    const std::size_t first = schedule.size() > most ? schedule.size() - most : 0;
    for (std::size_t i = first; i < schedule.size(); ++i) {
      out.push_back({{"version", schedule[i].version},
                     {"first_frame", schedule[i].first_frame},
                     {"snapshot_frame", schedule[i].snapshot_frame}});
    }
  }
  return out;
}

}  // namespace markerfill::server
