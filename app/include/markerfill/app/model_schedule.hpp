#pragma once

#include <optional>
#include <string>
#include <vector>

#include "markerfill/engine/streaming_filler.hpp"

namespace markerfill::app {

// A model schedule file of `markerfill record --schedule-out` ({"schedule": [...]}, or the bare
// array of {"version", "first_frame", "snapshot_frame"}); std::nullopt when it does not read.
[[nodiscard]] std::optional<std::vector<engine::ModelSpan>> read_model_schedule(
    const std::string& path);

}  // namespace markerfill::app
