#include "markerfill/app/evaluation_metrics.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace markerfill::app {

void ErrorAccumulator::add(const Eigen::Vector3d& truth_mm, const Eigen::Vector3d& estimate_mm,
                           double sd_mm) {
  if (!estimate_mm.allFinite()) {
    ++unfilled_;
    return;
  }
  const Eigen::Vector3d error = estimate_mm - truth_mm;
  const double squared = error.squaredNorm();
  errors_.push_back(std::sqrt(squared));
  sum_sq_ += squared;
  if (std::isfinite(sd_mm)) {
    ++sd_samples_;
    for (int axis = 0; axis < 3; ++axis) {
      const double e = std::abs(error(axis));
      within_1sd_ += e <= sd_mm ? 1 : 0;
      within_2sd_ += e <= 2.0 * sd_mm ? 1 : 0;
    }
  }
}

void ErrorAccumulator::merge(const ErrorAccumulator& other) {
  errors_.insert(errors_.end(), other.errors_.begin(), other.errors_.end());
  sum_sq_ += other.sum_sq_;
  unfilled_ += other.unfilled_;
  sd_samples_ += other.sd_samples_;
  within_1sd_ += other.within_1sd_;
  within_2sd_ += other.within_2sd_;
}

double nearest_rank_percentile(std::vector<double> values, double q) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const double n = static_cast<double>(values.size());
  auto rank = static_cast<std::size_t>(std::ceil(q * n));
  rank = std::clamp<std::size_t>(rank, 1, values.size());
  return values[rank - 1];
}

ErrorSummary ErrorAccumulator::summary() const {
  ErrorSummary s;
  s.samples = static_cast<std::int64_t>(errors_.size());
  s.unfilled = unfilled_;
  s.sd_samples = sd_samples_;
  if (!errors_.empty()) {
    const double n = static_cast<double>(errors_.size());
    s.mean_mm = std::accumulate(errors_.begin(), errors_.end(), 0.0) / n;
    s.rmse_mm = std::sqrt(sum_sq_ / n);
    s.p95_mm = nearest_rank_percentile(errors_, 0.95);
    s.max_mm = *std::max_element(errors_.begin(), errors_.end());
  }
  if (sd_samples_ > 0) {
    const double coordinates = 3.0 * static_cast<double>(sd_samples_);
    s.coverage_1sd = static_cast<double>(within_1sd_) / coordinates;
    s.coverage_2sd = static_cast<double>(within_2sd_) / coordinates;
  }
  return s;
}

}  // namespace markerfill::app
