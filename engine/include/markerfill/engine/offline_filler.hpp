#pragma once

#include <memory>

#include "markerfill/engine/exemplar_predictor.hpp"
#include "markerfill/engine/frame_estimate.hpp"
#include "markerfill/engine/gap_fusion.hpp"
#include "markerfill/engine/gap_refinement.hpp"
#include "markerfill/engine/relational_predictor.hpp"
#include "markerfill/engine/subspace_model.hpp"
#include "markerfill/engine/task_runner.hpp"
#include "markerfill/engine/types.hpp"

namespace markerfill::engine {

// Which predictors fill the interior gaps of an offline fill.
enum class FillMethod : std::uint8_t {
  subspace,    // the subspace smoother (+ refinements when `refine`), its own 1σ
  relational,  // bidirectional relational fill where it serves, else the subspace smoother
  exemplar,    // nearest-pose (exemplar) fill where it serves, else the subspace smoother
  fused,       // per gap, the best of subspace / relational / spline / exemplar / their mix
};

struct FillOptions {
  FillMethod method = FillMethod::fused;
  ModelOptions model;
  OutputOptions output;
  // Our offline defaults (see gap_refinement.hpp); `published()` turns them off. false: the
  // smoother alone, whatever `method` says (no refinement, no fusion).
  bool refine = true;
  RefineOptions refinement;
  // Choose the rank tolerance among these by held-out leave-one-marker-out error (empty, or a
  // fixed model.rank: use model.tol / model.rank as given).
  std::vector<double> tolerance_candidates{0.0025, 0.005, 0.01, 0.02, 0.04};
  // relational / fused: the predictors' settings and the leave-out fusion. For these methods
  // the 1σ of an interior gap is its measured leave-out error (gap_fusion.hpp); gaps at the
  // trial's edges and gaps with no room for a leave-out simulation keep the subspace estimate.
  RelationalOptions relational;
  ExemplarOptions exemplar;
  // The predictors FillMethod::fused chooses among (PredictorBits; the subspace smoother is
  // always built, it is the fallback).
  std::uint8_t fused_predictors =
      predictor_subspace | predictor_relational | predictor_spline | predictor_exemplar;
  FusionOptions fusion;
  // Runs the fill's independent parts (tolerance selection beside the model fit, the trial's
  // predictors beside the leave-out copy's); empty: one after the other on the calling thread.
  TaskRunner run_tasks;

  // The published method with its published defaults (Burke & Lasenby 2016): PCA of the
  // complete frames, rank rule tol 0.0025, Q from the std of frame differences, σ_R = 1e-3.
  static FillOptions published();
  // The single-predictor subspace fill with our refinements (the default before fusion).
  static FillOptions subspace();
};

struct FillReport {
  std::shared_ptr<const SubspaceModel> model;  // null when no model could be fitted
  std::int64_t filled_samples = 0;             // filled or coasted
  std::int64_t coasted_frames = 0;             // frames with no modelled marker observed
  std::int64_t unfillable_samples = 0;
  std::int64_t steady_state_steps = 0;  // filter steps that reused converged covariances
  double tolerance = 0.0;               // rank tolerance used (after selection)
  std::int64_t fused_gaps = 0;          // interior gaps filled by fusion (relational / fused)
};

// Offline gap filling of a whole trial (the published method, generalised): model from the
// trial, forward Kalman filter, RTS smoother, map back; observed coordinates kept as measured.
// With FillMethod::relational / fused the interior gaps are then re-filled by fusion. Fills
// FillResult::predictors. Independent parts run through options.run_tasks.
FillResult fill_offline(const FrameMatrix& frames, const FillOptions& options,
                        FillReport* report = nullptr);

// The same with a given model (e.g. learned from another trial).
// When `model_estimate` is given it receives mean + C·x̂ for every active marker at every frame.
FillResult fill_with_model(const FrameMatrix& frames, std::shared_ptr<const SubspaceModel> model,
                           const OutputOptions& options, FillReport* report = nullptr,
                           FrameMatrix* model_estimate = nullptr);

// Result for a trial nothing can be estimated for: observed samples pass, the rest unfillable.
FillResult pass_through(const FrameMatrix& frames);

}  // namespace markerfill::engine
