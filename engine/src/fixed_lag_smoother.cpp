#include "markerfill/engine/fixed_lag_smoother.hpp"

namespace markerfill::engine {

FixedLagSmoother::FixedLagSmoother(Eigen::Index lag_frames)
    : lag_(lag_frames < 0 ? 0 : lag_frames) {}

void FixedLagSmoother::push(FilterStep step) {
  steps_.push_back(std::move(step));
}

Vector FixedLagSmoother::oldest_state() const {
  const std::size_t n = steps_.size();
  Vector x = steps_[n - 1].x_post;
  for (std::size_t t = n - 1; t-- > 0;) {
    const Vector delta = x - steps_[t].x_post;
    x = steps_[t].x_post;
    x.noalias() += steps_[t].matrices->J * delta;
  }
  return x;
}

Vector FixedLagSmoother::oldest_variance(const Matrix& U) const {
  const std::size_t n = steps_.size();
  std::vector<std::uint64_t> key(n);
  for (std::size_t t = 0; t < n; ++t) key[t] = steps_[t].matrices->id;
  if (key == cache_key_ && cache_columns_ == U.cols()) return cache_value_;

  const StepMatrices& first = *steps_[0].matrices;
  Matrix PU = first.P_post * U;
  Vector variance = (U.array() * PU.array()).colwise().sum().transpose();
  Matrix W = U;
  for (std::size_t j = 1; j < n; ++j) {
    const StepMatrices& previous = *steps_[j - 1].matrices;
    const StepMatrices& current = *steps_[j].matrices;
    const Matrix next_W = previous.J.transpose() * W;
    W = next_W;
    const Matrix delta = current.P_post - current.P_prior;
    PU.noalias() = delta * W;
    variance += (W.array() * PU.array()).colwise().sum().transpose().matrix();
  }
  cache_key_ = std::move(key);
  cache_columns_ = U.cols();
  cache_value_ = variance;
  return variance;
}

void FixedLagSmoother::pop() {
  steps_.pop_front();
}

void FixedLagSmoother::clear() {
  steps_.clear();
  cache_key_.clear();
}

}  // namespace markerfill::engine
