#pragma once

#include <memory>

#include "markerfill/engine/frame_estimate.hpp"
#include "markerfill/engine/gap_predictor.hpp"
#include "markerfill/engine/gap_refinement.hpp"
#include "markerfill/engine/offline_filler.hpp"
#include "markerfill/engine/subspace_model.hpp"

namespace markerfill::engine {

// The subspace Kalman smoother as a gap predictor: at construction, one forward filter + RTS
// pass over the whole trial with `model`, then refine_gaps with `refinement` (pass
// spline_blend = false when the spline is fused as a predictor of its own). Serves the gaps whose
// samples are all filled or coasted.
class SubspacePredictor final : public GapPredictor {
 public:
  SubspacePredictor(const FrameMatrix& frames, std::shared_ptr<const SubspaceModel> model,
                    const Vector& model_error, const RefineOptions& refinement,
                    const OutputOptions& output, bool refine = true);

  [[nodiscard]] PredictorBits bit() const override { return predictor_subspace; }
  [[nodiscard]] std::optional<GapPrediction> predict(const Gap& gap) const override;

  // The whole-trial result (positions, states, sd) the predictions are read from.
  [[nodiscard]] const FillResult& result() const { return result_; }
  [[nodiscard]] FillResult& result() { return result_; }
  [[nodiscard]] const FillReport& report() const { return report_; }

 private:
  FillResult result_;
  FillReport report_;
};

}  // namespace markerfill::engine
