#include "markerfill/engine/baselines/linear.hpp"

#include <cstddef>
#include <vector>

#include "marker_samples.hpp"

namespace markerfill::engine::baselines {

FrameMatrix fill_linear(const FrameMatrix& frames) {
  FrameMatrix result = detail::observed_only(frames);
  const std::ptrdiff_t frame_count = frames.rows();
  const std::ptrdiff_t marker_count = frames.cols() / 3;

  for (std::ptrdiff_t marker = 0; marker < marker_count; ++marker) {
    const std::vector<std::ptrdiff_t> knots = detail::observed_frames(frames, marker);
    if (knots.empty()) continue;
    const std::ptrdiff_t first = knots.front();
    const std::ptrdiff_t last = knots.back();

    for (std::ptrdiff_t axis = 0; axis < 3; ++axis) {
      const std::ptrdiff_t col = 3 * marker + axis;
      for (std::ptrdiff_t frame = 0; frame < first; ++frame)
        result(frame, col) = frames(first, col);
      for (std::ptrdiff_t frame = last + 1; frame < frame_count; ++frame) {
        result(frame, col) = frames(last, col);
      }
      for (std::size_t i = 0; i + 1 < knots.size(); ++i) {
        const std::ptrdiff_t left = knots[i];
        const std::ptrdiff_t right = knots[i + 1];
        if (right - left < 2) continue;
        const double y_left = frames(left, col);
        const double slope_per_frame =
            (frames(right, col) - y_left) / static_cast<double>(right - left);
        for (std::ptrdiff_t frame = left + 1; frame < right; ++frame) {
          result(frame, col) = y_left + slope_per_frame * static_cast<double>(frame - left);
        }
      }
    }
  }
  return result;
}

}  // namespace markerfill::engine::baselines
