#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

namespace markerfill::app {

// Summary of the errors of one method on one condition, in mm.
struct ErrorSummary {
  std::int64_t samples = 0;   // hidden samples with an estimate
  std::int64_t unfilled = 0;  // hidden samples the method left without an estimate (NaN)
  double mean_mm = 0.0;       // mean 3-D Euclidean error
  double rmse_mm = 0.0;       // sqrt(mean squared 3-D error)
  double p95_mm = 0.0;        // nearest-rank 95th percentile of the 3-D error
  double max_mm = 0.0;
  // Per-axis coverage of the reported 1σ: fraction of hidden coordinates with
  // |error_axis| <= k·sd, over the samples that have a finite sd. Negative = no sd reported.
  double coverage_1sd = -1.0;
  double coverage_2sd = -1.0;
  std::int64_t sd_samples = 0;  // samples that counted for coverage
};

// Accumulates hidden-sample errors of one method on one condition.
class ErrorAccumulator {
 public:
  // A hidden sample: true and estimated position (mm) and the method's per-axis 1σ (mm; NaN
  // when the method gives none). A non-finite estimate counts as unfilled.
  void add(const Eigen::Vector3d& truth_mm, const Eigen::Vector3d& estimate_mm, double sd_mm);
  void merge(const ErrorAccumulator& other);
  [[nodiscard]] ErrorSummary summary() const;
  [[nodiscard]] std::int64_t samples() const { return static_cast<std::int64_t>(errors_.size()); }

 private:
  std::vector<double> errors_;  // 3-D errors, mm, in the order added
  double sum_sq_ = 0.0;
  std::int64_t unfilled_ = 0;
  std::int64_t sd_samples_ = 0;
  std::int64_t within_1sd_ = 0;  // coordinates
  std::int64_t within_2sd_ = 0;
};

// Nearest-rank percentile: the smallest value v of `values` such that at least q·n values are
// <= v (q in (0, 1]); 0 for no values. Sorts a copy.
double nearest_rank_percentile(std::vector<double> values, double q);

}  // namespace markerfill::app
