#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "markerfill/common/expected.hpp"

namespace markerfill::clients {

// `markerfill fill` refuses inputs whose estimated peak memory exceeds a cap (default 4 GiB,
// --max-memory-gib overrides, 0 = no cap) instead of dying of std::bad_alloc: 8 bytes ×
// (4·D² + 10·T·D) for T frames and D = 3·markers coordinates (the model's D×D moments and
// their working copies, and the per-frame estimates, covariances and output).
inline constexpr double default_fill_max_memory_gib = 4.0;
// Above this many markers the O(markers³) model fit takes noticeable time: announced.
inline constexpr std::int64_t slow_fit_markers = 300;

[[nodiscard]] double estimate_fill_bytes(std::int64_t frames, std::int64_t markers);

// One line explaining the refusal, or std::nullopt when the input fits under the cap.
[[nodiscard]] Expected<void, Error> check_fill_size(std::int64_t frames, std::int64_t markers,
                                                    double max_memory_gib);

}  // namespace markerfill::clients
