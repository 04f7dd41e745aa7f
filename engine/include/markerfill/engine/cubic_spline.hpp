#pragma once

#include "markerfill/engine/types.hpp"

namespace markerfill::engine {

// Cubic-spline gap filler, per marker coordinate (a comparison baseline and a gap predictor of
// the default offline fill).
//
// For each coordinate, an interpolating cubic spline through every observed sample of that
// marker (abscissa = frame index) is evaluated at the missing interior samples. End conditions
// are not-a-knot (third derivative continuous at the second and second-to-last knot) when the
// marker has >= 4 observed samples; with 3 samples it is the interpolating parabola, with 2 the
// straight line, with 1 a constant. Leading / trailing gaps are held at the first / last observed
// value, as in baselines::fill_linear. Observation rules, bit-for-bit passthrough of observed
// samples and NaN for never-observed markers are as in baselines::fill_linear. Cost O(frames) per
// coordinate.
[[nodiscard]] FrameMatrix fill_cubic_spline(const FrameMatrix& frames);

}  // namespace markerfill::engine
