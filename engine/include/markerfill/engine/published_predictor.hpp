#pragma once

#include <atomic>
#include <mutex>
#include <optional>

#include "markerfill/engine/gap_predictor.hpp"
#include "markerfill/engine/offline_filler.hpp"

namespace markerfill::engine {

// The published method (FillOptions::published(): the paper's model and smoother over the
// whole trial) as a gap predictor. It runs on the first predict() only (thread-safe), so a fill
// that never asks it pays nothing: the fusion consults it only on gaps without leave-out
// evidence that the exemplar cannot serve (FusionOptions::prior_order). Its bit is
// predictor_subspace (it is the low-dimensional Kalman smoother, with the published settings).
// `frames` must outlive the predictor.
class PublishedPredictor final : public GapPredictor {
 public:
  PublishedPredictor(const FrameMatrix& frames, const OutputOptions& output);

  [[nodiscard]] PredictorBits bit() const override { return predictor_subspace; }
  // Serves the gaps whose samples the published fill filled or coasted; its own 1σ as variance.
  [[nodiscard]] std::optional<GapPrediction> predict(const Gap& gap) const override;
  // Whether the published fill has run (for tests and the cost statement of the docs).
  [[nodiscard]] bool ran() const;

 private:
  const FrameMatrix& frames_;
  OutputOptions output_;
  mutable std::once_flag once_;
  mutable std::optional<FillResult> result_;
  mutable std::atomic<bool> ran_{false};
};

}  // namespace markerfill::engine
