#pragma once

#include <vector>

#include "markerfill/engine/kalman_filter.hpp"

namespace markerfill::engine {

// Rauch–Tung–Striebel smoother over a whole trial, for the random walk of SubspaceKalmanFilter:
//   x̂_t = x⁺_t + J_t (x̂_{t+1} − x⁺_t),   P̂_t = P⁺_t + J_t (P̂_{t+1} − P⁻_{t+1}) J_tᵀ,
// with J_t = P⁺_t (P⁻_{t+1})⁻¹ stored in each step.
struct SmoothedTrial {
  std::vector<Vector> x;  // x̂_t for every step
  // diag(U_tᵀ P̂_t U_t) for the steps with a non-empty direction matrix U_t (empty elsewhere).
  // Only these vectors are kept, never the T matrices P̂_t (a long trial would need GBs).
  std::vector<Vector> variance;
};

// `directions[t]` is U_t (d × k_t) or empty. In stretches where the step matrices are shared
// (steady state) and P̂ has converged, the covariance recursion is skipped.
SmoothedTrial rts_smooth(const std::vector<FilterStep>& steps,
                         const std::vector<Matrix>& directions);

}  // namespace markerfill::engine
