#pragma once

#include "markerfill/engine/types.hpp"

namespace markerfill::engine::baselines {

// Linear-interpolation gap filler, per marker coordinate.
//
// A marker sample counts as observed only when all three of its coordinates are finite; the
// three coordinates of a missing sample are estimated together. Interior gaps are interpolated
// linearly between the observed samples that bracket them; leading / trailing gaps are held at
// the first / last observed value. Observed samples are returned bit for bit; every sample of a
// marker that is never observed is NaN in all three coordinates.
[[nodiscard]] FrameMatrix fill_linear(const FrameMatrix& frames);

}  // namespace markerfill::engine::baselines
