#include "markerfill/engine/spline_predictor.hpp"

#include <cmath>

#include "markerfill/engine/cubic_spline.hpp"

namespace markerfill::engine {

SplinePredictor::SplinePredictor(const FrameMatrix& frames, Eigen::Index max_gap_frames)
    : spline_(static_cast<std::size_t>(frames.cols() / 3)),
      frame_count_(frames.rows()),
      max_gap_frames_(max_gap_frames) {
  if (max_gap_frames_ <= 0) return;
  std::vector<std::uint8_t> served(spline_.size(), 0);
  for (const Gap& gap : find_gaps(frames)) {
    if (gap.interior(frame_count_) && gap.length_frames <= max_gap_frames_) {
      served[static_cast<std::size_t>(gap.marker)] = 1;
    }
  }
  for (std::size_t k = 0; k < spline_.size(); ++k) {
    if (served[k] != 0) {
      spline_[k] = fill_cubic_spline(frames.middleCols(3 * static_cast<Eigen::Index>(k), 3));
    }
  }
}

std::optional<GapPrediction> SplinePredictor::predict(const Gap& gap) const {
  if (gap.length_frames <= 0 || gap.length_frames > max_gap_frames_ || gap.start_frame < 0 ||
      !gap.interior(frame_count_) || gap.marker < 0 ||
      gap.marker >= static_cast<Eigen::Index>(spline_.size())) {
    return std::nullopt;
  }
  const FrameMatrix& spline = spline_[static_cast<std::size_t>(gap.marker)];
  if (spline.rows() != frame_count_) return std::nullopt;
  GapPrediction out;
  out.positions = spline.block(gap.start_frame, 0, gap.length_frames, 3);
  if (!out.positions.allFinite()) return std::nullopt;
  out.variance = Vector::Constant(gap.length_frames, std::nan(""));
  return out;
}

}  // namespace markerfill::engine
