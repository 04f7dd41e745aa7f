#pragma once

#include <memory>
#include <utility>
#include <vector>

#include "markerfill/engine/frame_estimate.hpp"
#include "markerfill/engine/gap_predictor.hpp"
#include "markerfill/engine/gap_refinement.hpp"
#include "markerfill/engine/offline_filler.hpp"
#include "markerfill/engine/subspace_model.hpp"
#include "markerfill/engine/task_runner.hpp"

namespace markerfill::engine {

// Frame windows [first, second) of `frames` that hold every gap in `wanted` of a marker the
// model knows, each widened on both sides until it holds `margin_frames` frames in which every
// active marker is observed (or reaches the trial's edge); overlapping or touching windows are
// merged. A window therefore never cuts a gap of an active marker.
std::vector<std::pair<Eigen::Index, Eigen::Index>> smoothing_windows(const FrameMatrix& frames,
                                                                     const SubspaceModel& model,
                                                                     const std::vector<Gap>& wanted,
                                                                     Eigen::Index margin_frames);

// The subspace Kalman smoother as a gap predictor: at construction, forward filter + RTS with
// `model`, then refine_gaps with `refinement` (pass spline_blend = false when the spline is
// fused as a predictor of its own). Serves the gaps whose samples are all filled or coasted.
//
// With `windowed`, the smoother runs only over smoothing_windows(frames, model, wanted,
// margin_frames) (every gap when `wanted` is empty), each window from the filter's initial
// prior. A frame with every active marker observed pins the state to within σ_R of the data
// wherever the random walk's Q is much larger than σ_R, so what the full pass carries into a
// window through `margin_frames` such frames is negligible (only components that barely move
// keep a longer memory; the margin that makes the windowed fill equal the full pass is in
// docs/accuracy-fusion.md, "Design"). Outside the windows the result is the data (states
// observed / unfillable, sd NaN).
// Needs output.keep_observed (else the whole trial is smoothed). The windows are independent
// and are smoothed through `runner` (run_indexed).
class SubspacePredictor final : public GapPredictor {
 public:
  SubspacePredictor(const FrameMatrix& frames, std::shared_ptr<const SubspaceModel> model,
                    const Vector& model_error, const RefineOptions& refinement,
                    const OutputOptions& output, bool refine = true, bool windowed = false,
                    const std::vector<Gap>& wanted = {}, Eigen::Index margin_frames = 8,
                    const TaskRunner& runner = {});

  [[nodiscard]] PredictorBits bit() const override { return predictor_subspace; }
  [[nodiscard]] std::optional<GapPrediction> predict(const Gap& gap) const override;

  // The whole-trial result (positions, states, sd) the predictions are read from; `frames` is
  // the trial given at construction (outside the windows the result is the data).
  [[nodiscard]] FillResult result(const FrameMatrix& frames) const;
  [[nodiscard]] const FillReport& report() const { return report_; }

 private:
  struct Window {
    Eigen::Index first_frame = 0;
    FillResult result;  // the window's rows
  };
  std::vector<Window> windows_;  // ascending, disjoint
  Eigen::Index frame_count_ = 0;
  FillReport report_;
};

}  // namespace markerfill::engine
