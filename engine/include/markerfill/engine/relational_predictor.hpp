#pragma once

#include "markerfill/engine/gap_predictor.hpp"

namespace markerfill::engine {

enum class RelationalDirection : std::uint8_t {
  forward,        // from the last observed frame before the gap (causal)
  backward,       // from the first observed frame after the gap
  bidirectional,  // both, cross-faded linearly over the gap
};

struct RelationalOptions {
  RelationalDirection direction = RelationalDirection::bidirectional;
  int max_neighbours = 4;
  // Rigidity is scored on the frames next to the reference frame: max(min_window_frames, gap
  // length) of them, at most max_window_frames.
  Eigen::Index min_window_frames = 30;
  Eigen::Index max_window_frames = 300;
  // Neighbour weight 1 / (variance of its distance to the target + this), units².
  double variance_floor = 1.0;
  bool weighted = true;  // false: equal weights
};

// Relational (rigid-neighbour) fill: the missing marker moves with the weighted least-squares
// rigid motion (fit_rigid) of the neighbours that kept the most constant distance to it next to
// the gap, applied to its position at the reference frame. Rotation needs 3 neighbours observed
// in a frame; with 1–2 it is translation only. A neighbour qualifies when it is observed at the
// reference frame, in at least half the scoring window together with the target, and in at
// least half the gap frames. Cannot serve a gap when a frame has no qualifying neighbour (for
// bidirectional: on either side), or when the needed side of the gap is the trial's edge.
class RelationalPredictor final : public GapPredictor {
 public:
  RelationalPredictor(const FrameMatrix& frames, RelationalOptions options = {});

  [[nodiscard]] PredictorBits bit() const override { return predictor_relational; }
  [[nodiscard]] std::optional<GapPrediction> predict(const Gap& gap) const override;

 private:
  // One-sided fill from reference frame `reference`, scoring on frames walking `step` (−1 before,
  // +1 after) from it. valid[i] = 0 where no neighbour was observed.
  bool one_side(const Gap& gap, Eigen::Index reference, int step, GapPositions& positions,
                Vector& variance, std::vector<std::uint8_t>& valid) const;

  const FrameMatrix& frames_;
  RelationalOptions options_;
};

}  // namespace markerfill::engine
