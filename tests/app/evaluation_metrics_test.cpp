#include "markerfill/app/evaluation_metrics.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "markerfill/app/gap_simulation.hpp"

namespace markerfill::app {
namespace {

constexpr double nan = std::numeric_limits<double>::quiet_NaN();

TEST(ErrorAccumulator, HandCheckedExample) {
  ErrorAccumulator acc;
  const Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  acc.add(origin, {3, 4, 0}, 4.0);    // |e| = 5; axes within 1 sd: 3, within 2 sd: 3
  acc.add(origin, {1, 2, 2}, 1.0);    // |e| = 3; within 1 sd: 1 (x), within 2 sd: 3
  acc.add(origin, {0, 0, 0}, nan);    // |e| = 0; no sd: not counted for coverage
  acc.add(origin, {6, 0, 8}, 2.0);    // |e| = 10; within 1 sd: 1 (y), within 2 sd: 1
  acc.add(origin, {nan, 1, 1}, 1.0);  // no estimate: unfilled
  const ErrorSummary s = acc.summary();
  EXPECT_EQ(s.samples, 4);
  EXPECT_EQ(s.unfilled, 1);
  EXPECT_DOUBLE_EQ(s.mean_mm, 18.0 / 4.0);
  EXPECT_DOUBLE_EQ(s.rmse_mm, std::sqrt(134.0 / 4.0));
  EXPECT_DOUBLE_EQ(s.p95_mm, 10.0);  // nearest rank ceil(0.95·4) = 4 of {0, 3, 5, 10}
  EXPECT_DOUBLE_EQ(s.max_mm, 10.0);
  EXPECT_EQ(s.sd_samples, 3);
  EXPECT_DOUBLE_EQ(s.coverage_1sd, 5.0 / 9.0);
  EXPECT_DOUBLE_EQ(s.coverage_2sd, 7.0 / 9.0);
}

TEST(ErrorAccumulator, ErrorIsMeasuredFromTheTruth) {
  ErrorAccumulator acc;
  acc.add({100, -50, 20}, {101, -48, 22}, 2.0);  // error (1, 2, 2): |e| = 3
  const ErrorSummary s = acc.summary();
  EXPECT_DOUBLE_EQ(s.mean_mm, 3.0);
  EXPECT_DOUBLE_EQ(s.coverage_1sd, 1.0);
}

TEST(ErrorAccumulator, EmptyAndNoSd) {
  const ErrorSummary empty = ErrorAccumulator{}.summary();
  EXPECT_EQ(empty.samples, 0);
  EXPECT_LT(empty.coverage_1sd, 0.0);
  ErrorAccumulator acc;
  acc.add(Eigen::Vector3d::Zero(), {1, 0, 0}, nan);
  EXPECT_LT(acc.summary().coverage_1sd, 0.0);
  EXPECT_LT(acc.summary().coverage_2sd, 0.0);
}

TEST(NearestRankPercentile, TextbookValues) {
  std::vector<double> values;
  for (int i = 20; i >= 1; --i) values.push_back(i);              // unsorted input
  EXPECT_DOUBLE_EQ(nearest_rank_percentile(values, 0.95), 19.0);  // rank ceil(19) = 19
  EXPECT_DOUBLE_EQ(nearest_rank_percentile(values, 0.5), 10.0);
  EXPECT_DOUBLE_EQ(nearest_rank_percentile(values, 1.0), 20.0);
  EXPECT_DOUBLE_EQ(nearest_rank_percentile({15, 20, 35, 40, 50}, 0.4), 20.0);  // rank 2
  EXPECT_DOUBLE_EQ(nearest_rank_percentile({7}, 0.95), 7.0);
  EXPECT_DOUBLE_EQ(nearest_rank_percentile({}, 0.95), 0.0);
}

TEST(ErrorAccumulator, PropertiesOverRandomSamples) {
  for (std::uint64_t seed = 1; seed <= 30; ++seed) {
    GapRng rng(seed);
    const auto uniform = [&rng]() { return static_cast<double>(rng.below(1000001)) / 1e6; };
    const int n = 1 + static_cast<int>(rng.below(300));
    ErrorAccumulator whole;
    ErrorAccumulator first;
    ErrorAccumulator second;
    double sum = 0.0;
    double sum_sq = 0.0;
    double largest = 0.0;
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector3d truth(uniform(), uniform(), uniform());
      const Eigen::Vector3d estimate =
          truth + Eigen::Vector3d(uniform() - 0.5, uniform() - 0.5, uniform() - 0.5) * 20.0;
      const double sd = 5.0 * uniform();
      const double e = (estimate - truth).norm();
      sum += e;
      sum_sq += e * e;
      largest = std::max(largest, e);
      whole.add(truth, estimate, sd);
      (i % 3 == 0 ? first : second).add(truth, estimate, sd);
    }
    first.merge(second);
    const ErrorSummary a = whole.summary();
    const ErrorSummary b = first.summary();
    EXPECT_EQ(a.samples, n);
    EXPECT_NEAR(a.mean_mm, sum / n, 1e-9);
    EXPECT_NEAR(a.rmse_mm, std::sqrt(sum_sq / n), 1e-9);
    EXPECT_DOUBLE_EQ(a.max_mm, largest);
    EXPECT_GE(a.rmse_mm, a.mean_mm - 1e-12);
    EXPECT_LE(a.p95_mm, a.max_mm);
    EXPECT_LE(a.coverage_1sd, a.coverage_2sd);
    EXPECT_NEAR(a.mean_mm, b.mean_mm, 1e-9);
    EXPECT_DOUBLE_EQ(a.p95_mm, b.p95_mm);
    EXPECT_DOUBLE_EQ(a.coverage_1sd, b.coverage_1sd);
    EXPECT_DOUBLE_EQ(a.coverage_2sd, b.coverage_2sd);
  }
}

}  // namespace
}  // namespace markerfill::app
