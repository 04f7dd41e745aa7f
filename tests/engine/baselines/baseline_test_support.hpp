#pragma once

// Helpers shared by the baseline gap-filler tests.

#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include "markerfill/engine/types.hpp"

namespace markerfill::engine::baselines::testing {

inline constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Which marker samples are observed, frame-major (frames × markers).
struct ObservationMask {
  std::ptrdiff_t frame_count = 0;
  std::ptrdiff_t marker_count = 0;
  std::vector<bool> observed;

  ObservationMask(std::ptrdiff_t frames, std::ptrdiff_t markers)
      : frame_count(frames),
        marker_count(markers),
        observed(static_cast<std::size_t>(frames * markers), true) {}

  [[nodiscard]] bool at(std::ptrdiff_t frame, std::ptrdiff_t marker) const {
    return observed[static_cast<std::size_t>(frame * marker_count + marker)];
  }
  void set(std::ptrdiff_t frame, std::ptrdiff_t marker, bool value) {
    observed[static_cast<std::size_t>(frame * marker_count + marker)] = value;
  }
};

// Random gaps: every frame starts a gap with probability gap_start_probability; gap lengths are
// uniform in [1, max_gap_frames]. Frames listed in `keep` (per marker: frames that must stay
// observed) are never removed. At least `min_observed` samples of each marker are kept by
// clearing gaps from the front of the marker if needed.
inline ObservationMask random_gaps(std::mt19937_64& rng, std::ptrdiff_t frame_count,
                                   std::ptrdiff_t marker_count, double gap_start_probability,
                                   std::ptrdiff_t max_gap_frames, std::ptrdiff_t min_observed = 1) {
  ObservationMask mask(frame_count, marker_count);
  std::bernoulli_distribution start(gap_start_probability);
  std::uniform_int_distribution<std::ptrdiff_t> length(1,
                                                       std::max<std::ptrdiff_t>(max_gap_frames, 1));
  for (std::ptrdiff_t marker = 0; marker < marker_count; ++marker) {
    for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
      if (!start(rng)) continue;
      const std::ptrdiff_t end = std::min(frame_count, frame + length(rng));
      for (std::ptrdiff_t f = frame; f < end; ++f) mask.set(f, marker, false);
      frame = end;  // at least one observed frame between gaps
    }
    std::ptrdiff_t observed = 0;
    for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) observed += mask.at(frame, marker);
    for (std::ptrdiff_t frame = 0; frame < frame_count && observed < min_observed; ++frame) {
      if (!mask.at(frame, marker)) {
        mask.set(frame, marker, true);
        ++observed;
      }
    }
  }
  return mask;
}

// `truth` with every unobserved marker sample set to NaN.
inline FrameMatrix apply_mask(const FrameMatrix& truth, const ObservationMask& mask) {
  FrameMatrix result = truth;
  for (std::ptrdiff_t frame = 0; frame < mask.frame_count; ++frame) {
    for (std::ptrdiff_t marker = 0; marker < mask.marker_count; ++marker) {
      if (!mask.at(frame, marker)) result.block<1, 3>(frame, 3 * marker).setConstant(kNaN);
    }
  }
  return result;
}

inline std::uint64_t bits_of(double value) {
  return std::bit_cast<std::uint64_t>(value);
}

// Every fully observed marker sample of `input` is in `output` bit for bit; every other sample
// of `output` is either finite in all three coordinates or NaN in all three.
inline void expect_observed_passthrough(const FrameMatrix& input, const FrameMatrix& output) {
  ASSERT_EQ(input.rows(), output.rows());
  ASSERT_EQ(input.cols(), output.cols());
  for (std::ptrdiff_t frame = 0; frame < input.rows(); ++frame) {
    for (std::ptrdiff_t marker = 0; marker < input.cols() / 3; ++marker) {
      if (marker_observed(input, frame, marker)) {
        for (std::ptrdiff_t axis = 0; axis < 3; ++axis) {
          const std::ptrdiff_t col = 3 * marker + axis;
          ASSERT_EQ(bits_of(input(frame, col)), bits_of(output(frame, col)))
              << "frame " << frame << " col " << col;
        }
      } else {
        const int finite = std::isfinite(output(frame, 3 * marker)) +
                           std::isfinite(output(frame, 3 * marker + 1)) +
                           std::isfinite(output(frame, 3 * marker + 2));
        ASSERT_TRUE(finite == 0 || finite == 3) << "frame " << frame << " marker " << marker;
      }
    }
  }
}

// True when every coordinate of `marker` is NaN in every frame of `matrix`.
inline bool marker_all_nan(const FrameMatrix& matrix, std::ptrdiff_t marker) {
  return matrix.middleCols(3 * marker, 3).array().isNaN().all();
}

}  // namespace markerfill::engine::baselines::testing
