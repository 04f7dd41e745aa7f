#pragma once

#include <vector>

#include "markerfill/engine/kalman_filter.hpp"

namespace markerfill::engine {

// Rauch–Tung–Striebel smoother over a whole trial, for the random walk of SubspaceKalmanFilter:
//   x̂_t = x⁺_t + J_t (x̂_{t+1} − x⁺_t),   P̂_t = P⁺_t + J_t (P̂_{t+1} − P⁻_{t+1}) J_tᵀ,
// with J_t = P⁺_t (P⁻_{t+1})⁻¹ stored in each step.
struct SmoothedTrial {
  std::vector<Vector> x;  // x̂_t for every step
  // P̂_t, computed only for the steps where `want_covariance[t]` was set (empty elsewhere).
  std::vector<Matrix> P;
};

SmoothedTrial rts_smooth(const std::vector<FilterStep>& steps,
                         const std::vector<std::uint8_t>& want_covariance);

}  // namespace markerfill::engine
