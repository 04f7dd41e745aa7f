#pragma once

#include <memory>

#include "markerfill/engine/frame_estimate.hpp"
#include "markerfill/engine/gap_refinement.hpp"
#include "markerfill/engine/subspace_model.hpp"
#include "markerfill/engine/types.hpp"

namespace markerfill::engine {

struct FillOptions {
  ModelOptions model;
  OutputOptions output;
  // Our offline defaults (see gap_refinement.hpp); `published()` turns them off.
  bool refine = true;
  RefineOptions refinement;
  // Choose the rank tolerance among these by held-out leave-one-marker-out error (empty, or a
  // fixed model.rank: use model.tol / model.rank as given).
  std::vector<double> tolerance_candidates{0.0025, 0.005, 0.01, 0.02, 0.04};

  // The published method with its published defaults (Burke & Lasenby 2016): PCA of the
  // complete frames, rank rule tol 0.0025, Q from the std of frame differences, σ_R = 1e-3.
  static FillOptions published();
};

struct FillReport {
  std::shared_ptr<const SubspaceModel> model;  // null when no model could be fitted
  std::int64_t filled_samples = 0;      // filled or coasted
  std::int64_t coasted_frames = 0;      // frames with no modelled marker observed
  std::int64_t unfillable_samples = 0;
  std::int64_t steady_state_steps = 0;  // filter steps that reused converged covariances
  double tolerance = 0.0;               // rank tolerance used (after selection)
};

// Offline gap filling of a whole trial (the published method, generalised): model from the
// trial, forward Kalman filter, RTS smoother, map back; observed coordinates kept as measured.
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
