#pragma once

#include <deque>
#include <vector>

#include "markerfill/engine/kalman_filter.hpp"

namespace markerfill::engine {

// Fixed-lag RTS smoother: holds the last lag+1 filter steps; once full, the oldest step's
// smoothed estimate uses every step after it in the window. Per output frame this is one
// backward pass over the stored gains, O(L·d²), never a fresh RTS with inverses.
class FixedLagSmoother {
 public:
  explicit FixedLagSmoother(Eigen::Index lag_frames);

  void push(FilterStep step);
  [[nodiscard]] bool ready() const { return static_cast<Eigen::Index>(steps_.size()) > lag_; }
  [[nodiscard]] bool empty() const { return steps_.empty(); }
  [[nodiscard]] Eigen::Index size() const { return static_cast<Eigen::Index>(steps_.size()); }
  [[nodiscard]] Eigen::Index lag_frames() const { return lag_; }
  [[nodiscard]] const FilterStep& oldest() const { return steps_.front(); }
  [[nodiscard]] const FilterStep& newest() const { return steps_.back(); }

  // x̂ of the oldest held step given every step pushed since.
  [[nodiscard]] Vector oldest_state() const;

  // diag(Uᵀ P̂ U) for the oldest step, U is d × k. Uses
  //   P̂_0 = P⁺_0 + Σ_{j≥1} B_j (P⁺_j − P⁻_j) B_jᵀ,  B_j = J_0 J_1 … J_{j−1},
  // propagating W_j = B_jᵀ U, so the cost is O(L·d²·k) instead of O(L·d³). The result is
  // cached on the identities of the window's step matrices: in a steady stretch (same
  // markers missing, converged filter) it is computed once.
  [[nodiscard]] Vector oldest_variance(const Matrix& U) const;

  void pop();
  void clear();

 private:
  Eigen::Index lag_;
  std::deque<FilterStep> steps_;
  mutable std::vector<std::uint64_t> cache_key_;
  mutable Eigen::Index cache_columns_ = -1;
  mutable Vector cache_value_;
};

}  // namespace markerfill::engine
