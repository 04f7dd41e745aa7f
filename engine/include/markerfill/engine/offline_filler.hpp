#pragma once

#include <memory>

#include "markerfill/engine/frame_estimate.hpp"
#include "markerfill/engine/subspace_model.hpp"
#include "markerfill/engine/types.hpp"

namespace markerfill::engine {

struct FillOptions {
  ModelOptions model;
  OutputOptions output;
};

struct FillReport {
  std::shared_ptr<const SubspaceModel> model;  // null when no model could be fitted
  std::int64_t filled_samples = 0;      // filled or coasted
  std::int64_t coasted_frames = 0;      // frames with no modelled marker observed
  std::int64_t unfillable_samples = 0;
  std::int64_t steady_state_steps = 0;  // filter steps that reused converged covariances
};

// Offline gap filling of a whole trial (the published method, generalised): model from the
// trial, forward Kalman filter, RTS smoother, map back; observed coordinates kept as measured.
FillResult fill_offline(const FrameMatrix& frames, const FillOptions& options,
                        FillReport* report = nullptr);

// The same with a given model (e.g. learned from another trial).
FillResult fill_with_model(const FrameMatrix& frames, std::shared_ptr<const SubspaceModel> model,
                           const OutputOptions& options, FillReport* report = nullptr);

// Result for a trial nothing can be estimated for: observed samples pass, the rest unfillable.
FillResult pass_through(const FrameMatrix& frames);

}  // namespace markerfill::engine
