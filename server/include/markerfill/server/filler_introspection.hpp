#pragma once

#include <algorithm>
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

// The entries from index `unsent` on and at least the newest `most`, [{"version",
// "first_frame", "snapshot_frame"}, ...] in schedule order: a status stays small however long
// the stream runs, and with `unsent` = the entries no earlier status carried, a subscriber that
// gets every status gets every entry however many swaps happen between two.
template <class Filler>
[[nodiscard]] nlohmann::json model_schedule_of(const Filler& filler, std::size_t most,
                                               std::size_t unsent = SIZE_MAX) {
  nlohmann::json out = nlohmann::json::array();
  if constexpr (requires { filler.model_schedule(); }) {
    const auto& schedule = filler.model_schedule();
    const std::size_t first =
        std::min(unsent, schedule.size() > most ? schedule.size() - most : std::size_t{0});
    for (std::size_t i = first; i < schedule.size(); ++i) {
      out.push_back({{"version", schedule[i].version},
                     {"first_frame", schedule[i].first_frame},
                     {"snapshot_frame", schedule[i].snapshot_frame}});
    }
  }
  return out;
}

// How many entries model_schedule() has (0 for engines without it).
template <class Filler>
[[nodiscard]] std::size_t model_schedule_size_of(const Filler& filler) {
  if constexpr (requires { filler.model_schedule(); }) {
    return filler.model_schedule().size();
  } else {
    return 0;
  }
}

}  // namespace markerfill::server
