#include "marker_samples.hpp"

#include <limits>

namespace markerfill::engine::baselines::detail {

std::vector<std::ptrdiff_t> observed_frames(const FrameMatrix& frames, std::ptrdiff_t marker) {
  std::vector<std::ptrdiff_t> result;
  for (std::ptrdiff_t frame = 0; frame < frames.rows(); ++frame) {
    if (marker_observed(frames, frame, marker)) result.push_back(frame);
  }
  return result;
}

FrameMatrix observed_only(const FrameMatrix& frames) {
  FrameMatrix result = frames;
  const std::ptrdiff_t marker_count = frames.cols() / 3;
  for (std::ptrdiff_t frame = 0; frame < frames.rows(); ++frame) {
    for (std::ptrdiff_t marker = 0; marker < marker_count; ++marker) {
      if (!marker_observed(frames, frame, marker)) {
        result.block<1, 3>(frame, 3 * marker).setConstant(std::numeric_limits<double>::quiet_NaN());
      }
    }
  }
  return result;
}

}  // namespace markerfill::engine::baselines::detail
