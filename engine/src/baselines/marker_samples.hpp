#pragma once

// Internal helpers shared by the baseline fillers (not installed, not part of the public API).

#include <cstddef>
#include <vector>

#include "markerfill/engine/types.hpp"

namespace markerfill::engine::baselines::detail {

// Frames in which all three coordinates of `marker` are finite, ascending.
std::vector<std::ptrdiff_t> observed_frames(const FrameMatrix& frames, std::ptrdiff_t marker);

// Copy of `frames` in which every marker sample that is not fully observed has all three
// coordinates set to NaN, so a partially finite sample never leaks into an output.
FrameMatrix observed_only(const FrameMatrix& frames);

}  // namespace markerfill::engine::baselines::detail
