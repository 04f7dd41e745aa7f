#include "markerfill/engine/fixed_lag_smoother.hpp"

#include <algorithm>

namespace markerfill::engine {

FixedLagSmoother::FixedLagSmoother(Eigen::Index lag_frames)
    : lag_(lag_frames < 0 ? 0 : lag_frames) {}

FixedLagSmoother::StepMap FixedLagSmoother::make_map(const FilterStep& step) {
  const StepMatrices& m = *step.matrices;
  if (step.matrices != c_for_) {
    Matrix C = m.P_post;
    C.noalias() -= m.J * m.P_post;
    c_ = std::make_shared<const Matrix>(0.5 * (C + C.transpose()));
    c_for_ = step.matrices;
  }
  StepMap map;
  map.matrices = step.matrices;
  map.C = c_;
  map.b = step.x_post;
  map.b.noalias() -= m.J * step.x_post;
  return map;
}

void FixedLagSmoother::compose_onto(const StepMap& outer, const Affine& inner, Affine& out) const {
  const Matrix& J = outer.matrices->J;
  out.A.noalias() = J * inner.A;
  out.b.noalias() = J * inner.b;
  out.b += outer.b;
  const Matrix JC = J * inner.C;
  out.C.noalias() = JC * J.transpose();
  out.C += *outer.C;
}

void FixedLagSmoother::append_to(Affine& running, const StepMap& inner) const {
  const Matrix AC = running.A * *inner.C;
  running.C.noalias() += AC * running.A.transpose();
  running.b.noalias() += running.A * inner.b;
  const Matrix AJ = running.A * inner.matrices->J;
  running.A = AJ;
}

void FixedLagSmoother::push(FilterStep step, bool smoothed) {
  if (!steps_.empty()) {
    if (composing_) {
      StepMap map = make_map(steps_.back());
      if (open_maps_.empty()) {
        open_total_.A = map.matrices->J;
        open_total_.b = map.b;
        open_total_.C = *map.C;
      } else {
        append_to(open_total_, map);
      }
      open_maps_.push_back(std::move(map));
    } else {
      ++dead_front_;
    }
  }
  if (mode_ == 0) mode_ = lag_ > 2 * step.x_post.size() ? 1 : 2;
  // The first step that will be asked for needs only the maps from itself on.
  if (smoothed && mode_ == 1) composing_ = true;
  steps_.push_back(std::move(step));
  smoothed_.push_back(smoothed ? 1 : 0);
  smoothed_held_ += smoothed ? 1 : 0;
  if (composing_) schedule();
}

void FixedLagSmoother::build_steps(Block& block, std::size_t steps) {
  while (steps-- > 0 && block.built > 0) {
    const std::size_t i = --block.built;
    Affine& out = block.suffix[i];
    const StepMap& map = block.maps[i];
    if (i + 1 == block.maps.size()) {
      out.A = map.matrices->J;
      out.b = map.b;
      out.C = *map.C;
    } else {
      compose_onto(map, block.suffix[i + 1], out);
    }
  }
}

void FixedLagSmoother::schedule() {
  std::size_t closed_live = dead_front_;
  for (const Block& block : closed_) closed_live += block.live();
  // Close the open block once it is as long as everything older: block lengths double while
  // the window fills and settle near L/2 in a steady stream.
  if (!open_maps_.empty() && open_maps_.size() >= closed_live) {
    Block block;
    block.maps = std::move(open_maps_);
    open_maps_.clear();
    block.total = std::move(open_total_);
    open_total_ = Affine{};
    const std::size_t n = block.maps.size();
    block.suffix.reserve(n);
    for (std::size_t i = 0; i < n; ++i) {
      if (spare_.empty()) {
        block.suffix.emplace_back();
      } else {
        block.suffix.push_back(std::move(spare_.back()));
        spare_.pop_back();
      }
    }
    block.built = n;
    closed_.push_back(std::move(block));
  }
  // Each incomplete block must be complete when every map older than it has been popped (one
  // map per pop): spread its remaining suffix steps over those pops.
  std::size_t ahead = dead_front_;
  for (Block& block : closed_) {
    if (block.built > 0) {
      const std::size_t budget = ahead == 0 ? block.built : (block.built + ahead - 1) / ahead;
      build_steps(block, std::max<std::size_t>(budget, 1));
    }
    ahead += block.live();
  }
}

void FixedLagSmoother::pop() {
  steps_.pop_front();
  smoothed_held_ -= smoothed_.front();
  smoothed_.pop_front();
  if (dead_front_ > 0) {
    --dead_front_;
  } else if (!closed_.empty()) {
    Block& block = closed_.front();
    block.maps[block.front].matrices.reset();
    block.maps[block.front].C.reset();
    ++block.front;
    if (block.live() == 0) {
      for (Affine& a : block.suffix) spare_.push_back(std::move(a));
      closed_.pop_front();
    }
  }
  if (smoothed_held_ == 0 && composing_) {
    // No held step is asked for any more: stop composing until one is pushed.
    const std::size_t maps = steps_.empty() ? 0 : steps_.size() - 1;
    release_all();
    dead_front_ = maps;
    composing_ = false;
  }
  if (composing_) schedule();
}

void FixedLagSmoother::release_all() {
  for (Block& block : closed_)
    for (Affine& a : block.suffix) spare_.push_back(std::move(a));
  closed_.clear();
  open_maps_.clear();
  open_total_ = Affine{};
  dead_front_ = 0;
}

const FixedLagSmoother::Affine& FixedLagSmoother::oldest_block_map(const Block& block) const {
  return block.front == 0 ? block.total : block.suffix[block.front];
}

Vector FixedLagSmoother::oldest_state() const {
  if (!composing_ || dead_front_ > 0) return backward_state();
  Vector x = steps_.back().x_post;
  Vector next;
  const auto apply = [&](const Affine& a) {
    next = a.b;
    next.noalias() += a.A * x;
    x.swap(next);
  };
  if (!open_maps_.empty()) apply(open_total_);
  for (std::size_t i = closed_.size(); i-- > 0;)
    apply(i == 0 ? oldest_block_map(closed_[0]) : closed_[i].total);
  return x;
}

Vector FixedLagSmoother::oldest_variance(const Matrix& U) const {
  if (!composing_ || dead_front_ > 0) return backward_variance(U);
  Vector variance = Vector::Zero(U.cols());
  Matrix W = U;
  Matrix CW;
  Matrix next;
  const auto apply = [&](const Affine& a) {
    CW.noalias() = a.C * W;
    variance += (W.array() * CW.array()).colwise().sum().transpose().matrix();
    next.noalias() = a.A.transpose() * W;
    W.swap(next);
  };
  for (std::size_t i = 0; i < closed_.size(); ++i)
    apply(i == 0 ? oldest_block_map(closed_[0]) : closed_[i].total);
  if (!open_maps_.empty()) apply(open_total_);
  CW.noalias() = steps_.back().matrices->P_post * W;
  variance += (W.array() * CW.array()).colwise().sum().transpose().matrix();
  return variance;
}

// The textbook backward pass over the held steps (short lags, and a step whose maps were not
// composed).
Vector FixedLagSmoother::backward_state() const {
  const std::size_t n = steps_.size();
  Vector x = steps_[n - 1].x_post;
  for (std::size_t t = n - 1; t-- > 0;) {
    const Vector delta = x - steps_[t].x_post;
    x = steps_[t].x_post;
    x.noalias() += steps_[t].matrices->J * delta;
  }
  return x;
}

Vector FixedLagSmoother::backward_variance(const Matrix& U) const {
  // P̂_0 = P⁺_0 + Σ_{j≥1} B_j (P⁺_j − P⁻_j) B_jᵀ,  B_j = J_0 J_1 … J_{j−1}, with W_j = B_jᵀ U:
  // O(L·d²·k).
  const std::size_t n = steps_.size();
  std::vector<std::uint64_t> key(n);
  for (std::size_t t = 0; t < n; ++t) key[t] = steps_[t].matrices->id;
  if (key == cache_key_ && cache_columns_ == U.cols()) return cache_value_;
  Matrix PU = steps_[0].matrices->P_post * U;
  Vector variance = (U.array() * PU.array()).colwise().sum().transpose();
  Matrix W = U;
  for (std::size_t j = 1; j < n; ++j) {
    const Matrix next_W = steps_[j - 1].matrices->J.transpose() * W;
    W = next_W;
    // P⁻_j is the previous step's P_next_prior (the steps are consecutive).
    const Matrix delta = steps_[j].matrices->P_post - steps_[j - 1].matrices->P_next_prior;
    PU.noalias() = delta * W;
    variance += (W.array() * PU.array()).colwise().sum().transpose().matrix();
  }
  cache_key_ = std::move(key);
  cache_columns_ = U.cols();
  cache_value_ = variance;
  return variance;
}

void FixedLagSmoother::clear() {
  steps_.clear();
  smoothed_.clear();
  smoothed_held_ = 0;
  release_all();
  composing_ = false;
  cache_key_.clear();
}

}  // namespace markerfill::engine
