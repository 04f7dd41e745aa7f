#pragma once

#include <memory>
#include <optional>
#include <vector>

#include "markerfill/engine/types.hpp"

namespace markerfill::engine {

// One run of missing samples of one marker: frames [start_frame, end_frame()).
struct Gap {
  Eigen::Index marker = 0;
  Eigen::Index start_frame = 0;
  Eigen::Index length_frames = 0;

  [[nodiscard]] Eigen::Index end_frame() const { return start_frame + length_frames; }
  // Observed frames exist on both sides (start_frame - 1 and end_frame()).
  [[nodiscard]] bool interior(Eigen::Index frame_count) const {
    return start_frame > 0 && end_frame() < frame_count;
  }
};

using GapPositions = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

// A predictor's estimate of one gap: a row per gap frame, in the trial's length unit.
struct GapPrediction {
  GapPositions positions;  // length_frames × 3
  Vector variance;         // length_frames: the predictor's own per-axis variance (units²)
};

// Predicts the missing samples of a marker over a gap of the trial it was built for. The trial
// is bound at construction (whole-trial predictors such as the smoother run once there).
class GapPredictor {
 public:
  virtual ~GapPredictor() = default;
  [[nodiscard]] virtual PredictorBits bit() const = 0;
  // std::nullopt when the predictor cannot serve the gap (no model for the marker, no
  // neighbour observed with it, gap too long or at the trial's edge for this predictor).
  [[nodiscard]] virtual std::optional<GapPrediction> predict(const Gap& gap) const = 0;
};

using PredictorSet = std::vector<std::unique_ptr<GapPredictor>>;

// Every maximal run of missing samples, marker by marker, in frame order (a sample is missing
// unless all three coordinates are finite). Markers never observed give no gap.
std::vector<Gap> find_gaps(const FrameMatrix& frames);

// The gap's samples as a fill filled them (`fill` holds the trial's frames from
// `first_frame` on), its sd² as their variance; std::nullopt unless every sample of the gap was
// filled or coasted there.
std::optional<GapPrediction> prediction_from_fill(const FillResult& fill, Eigen::Index first_frame,
                                                  const Gap& gap);

}  // namespace markerfill::engine
