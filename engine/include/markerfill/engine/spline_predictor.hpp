#pragma once

#include <vector>

#include "markerfill/engine/gap_predictor.hpp"

namespace markerfill::engine {

// Cubic spline through the marker's own samples (fill_cubic_spline, computed once at
// construction for each marker that has an interior gap it can serve) as a gap predictor.
// Serves interior gaps of at most max_gap_frames frames: over longer gaps a spline swings far
// from the data.
class SplinePredictor final : public GapPredictor {
 public:
  SplinePredictor(const FrameMatrix& frames, Eigen::Index max_gap_frames);

  [[nodiscard]] PredictorBits bit() const override { return predictor_spline; }
  [[nodiscard]] std::optional<GapPrediction> predict(const Gap& gap) const override;

 private:
  std::vector<FrameMatrix> spline_;  // per marker: frames × 3, empty when no gap is served
  Eigen::Index frame_count_;
  Eigen::Index max_gap_frames_;
};

}  // namespace markerfill::engine
