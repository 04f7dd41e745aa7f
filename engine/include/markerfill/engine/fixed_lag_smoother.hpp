#pragma once

#include <cstddef>
#include <deque>
#include <memory>
#include <vector>

#include "markerfill/engine/kalman_filter.hpp"

namespace markerfill::engine {

// Fixed-lag RTS smoother: holds the last lag+1 filter steps; once full, the oldest step's
// smoothed estimate uses every step after it in the window.
//
// One backward RTS step of the random walk is an affine map of the smoothed pair (x̂, P̂):
//   x̂_t = J_t x̂_{t+1} + (I − J_t) x⁺_t,   P̂_t = J_t P̂_{t+1} J_tᵀ + (I − J_t) P⁺_t
// (x̂_t = x⁺_t + J_t (x̂_{t+1} − x⁻_{t+1}) with x⁻_{t+1} = x⁺_t and J_t P⁻_{t+1} J_tᵀ = J_t P⁺_t).
// Such maps compose associatively, so the window [0, n) is a sliding-window aggregation of the
// maps of steps 0..n−2 applied to the newest step's (x⁺, P⁺). The window is kept as a queue of
// blocks, each with the suffix compositions of its maps (built from the block's end backwards,
// a bounded number per push or pop so that a block is complete before it becomes the oldest),
// and the newest, still open block with one running composition. Per frame this costs a few
// d×d products (O(d³)) whatever the lag, where a backward pass over the window costs O(L·d²·k);
// a query is O(B·d²·k) for B blocks (B ≤ 3 in a steady stream, ≤ log₂ L right after filling).
// The compositions pay off when the lag is long against the rank (L > 2d, e.g. 1 000 Hz
// streams); for a short lag the smoother keeps the backward pass over the window, whose
// variance is cached on the identities of the window's step matrices (computed once in a
// steady stretch: same markers missing, converged filter).
// Steps pushed with `smoothed` false promise that their own estimate is never asked for: while
// no held step is asked for (no gap in the window) the smoother composes nothing at all, and
// the maps older than the oldest step that will be asked for are never composed.
class FixedLagSmoother {
 public:
  explicit FixedLagSmoother(Eigen::Index lag_frames);

  void push(FilterStep step, bool smoothed = true);
  [[nodiscard]] bool ready() const { return static_cast<Eigen::Index>(steps_.size()) > lag_; }
  [[nodiscard]] bool empty() const { return steps_.empty(); }
  [[nodiscard]] Eigen::Index size() const { return static_cast<Eigen::Index>(steps_.size()); }
  [[nodiscard]] Eigen::Index lag_frames() const { return lag_; }
  [[nodiscard]] const FilterStep& oldest() const { return steps_.front(); }
  [[nodiscard]] const FilterStep& newest() const { return steps_.back(); }

  // x̂ of the oldest held step given every step pushed since. For a step pushed with
  // `smoothed` false this falls back to a backward pass, O(L·d²).
  [[nodiscard]] Vector oldest_state() const;

  // diag(Uᵀ P̂ U) for the oldest step, U is d × k.
  [[nodiscard]] Vector oldest_variance(const Matrix& U) const;

  void pop();
  void clear();

 private:
  // v ↦ A v + b on states, P ↦ A P Aᵀ + C on covariances.
  struct Affine {
    Matrix A;
    Vector b;
    Matrix C;
  };
  // The map of one step that is no longer the newest.
  struct StepMap {
    std::shared_ptr<const StepMatrices> matrices;  // A = J
    std::shared_ptr<const Matrix> C;               // (I − J) P⁺, shared by equal matrices
    Vector b;                                      // (I − J) x⁺
  };
  struct Block {
    std::vector<StepMap> maps;   // oldest first
    std::vector<Affine> suffix;  // suffix[i] = maps[i] ∘ … ∘ maps.back(), for i ≥ built
    std::size_t built = 0;       // suffix is valid from here on; complete when 0
    std::size_t front = 0;       // maps before this one are popped
    Affine total;                // maps[0] ∘ … ∘ maps.back()
    [[nodiscard]] std::size_t live() const { return maps.size() - front; }
  };

  [[nodiscard]] StepMap make_map(const FilterStep& step);
  void compose_onto(const StepMap& outer, const Affine& inner, Affine& out) const;
  void append_to(Affine& running, const StepMap& inner) const;
  void build_steps(Block& block, std::size_t steps);
  void schedule();
  [[nodiscard]] const Affine& oldest_block_map(const Block& block) const;
  [[nodiscard]] Vector backward_state() const;
  [[nodiscard]] Vector backward_variance(const Matrix& U) const;
  void release_all();

  Eigen::Index lag_;
  std::deque<FilterStep> steps_;
  std::deque<std::uint8_t> smoothed_;  // aligned with steps_
  std::size_t smoothed_held_ = 0;
  // The oldest maps, not composed (no held step older than them is asked for); the open
  // block and closed_ hold the newer ones. Only these exist while composing_ is false.
  std::size_t dead_front_ = 0;
  bool composing_ = false;
  int mode_ = 0;  // 0: not decided (no step yet), 1: compose, 2: backward pass
  mutable std::vector<std::uint64_t> cache_key_;
  mutable Eigen::Index cache_columns_ = -1;
  mutable Vector cache_value_;
  std::deque<Block> closed_;  // oldest first
  std::vector<StepMap> open_maps_;
  Affine open_total_;
  std::shared_ptr<const StepMatrices> c_for_;  // the matrices c_ was computed for
  std::shared_ptr<const Matrix> c_;
  std::vector<Affine> spare_;  // suffix storage of consumed blocks, reused
};

}  // namespace markerfill::engine
