#include "markerfill/engine/spline_predictor.hpp"

#include <cmath>

#include "markerfill/engine/cubic_spline.hpp"

namespace markerfill::engine {

SplinePredictor::SplinePredictor(const FrameMatrix& frames, Eigen::Index max_gap_frames)
    : max_gap_frames_(max_gap_frames) {
  if (max_gap_frames_ > 0) spline_ = fill_cubic_spline(frames);
}

std::optional<GapPrediction> SplinePredictor::predict(const Gap& gap) const {
  if (gap.length_frames <= 0 || gap.length_frames > max_gap_frames_ || gap.start_frame < 0 ||
      !gap.interior(spline_.rows())) {
    return std::nullopt;
  }
  GapPrediction out;
  out.positions = spline_.block(gap.start_frame, 3 * gap.marker, gap.length_frames, 3);
  if (!out.positions.allFinite()) return std::nullopt;
  out.variance = Vector::Constant(gap.length_frames, std::nan(""));
  return out;
}

}  // namespace markerfill::engine
