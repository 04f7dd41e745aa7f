#include "markerfill/server/latency_stats.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

namespace markerfill::server {
namespace {

// One bucket is a factor 2^(1/8); the reported middle is within half a bucket of its edges.
const double bucket_ratio = std::exp2(1.0 / LatencyStats::buckets_per_octave);

TEST(ServerLatencyStats, EmptyReportsZero) {
  const LatencyStats stats;
  EXPECT_EQ(stats.count(), 0U);
  EXPECT_EQ(stats.quantile_ns(0.5), 0);
  EXPECT_EQ(stats.to_json()["p99_ns"], 0);
}

TEST(ServerLatencyStats, QuantilesWithinOneBucketOfTheExactOnes) {
  for (std::uint64_t seed = 1; seed <= 40; ++seed) {
    std::mt19937_64 rng(seed);
    std::lognormal_distribution<double> dist(std::log(50'000.0), 1.0 + 0.05 * seed);
    const std::size_t n = 1 + (rng() % 5000);
    LatencyStats stats;
    std::vector<std::int64_t> samples;
    for (std::size_t i = 0; i < n; ++i) {
      const auto v = static_cast<std::int64_t>(std::max(1.0, dist(rng)));
      samples.push_back(v);
      stats.record(v);
    }
    std::sort(samples.begin(), samples.end());
    ASSERT_EQ(stats.count(), n);
    EXPECT_EQ(stats.max_ns(), samples.back());
    for (double q : {0.0, 0.1, 0.5, 0.9, 0.99, 1.0}) {
      const std::size_t rank = std::max<std::size_t>(
          1, static_cast<std::size_t>(std::ceil(q * static_cast<double>(n))));
      const double exact = static_cast<double>(samples[rank - 1]);
      const double got = static_cast<double>(stats.quantile_ns(q));
      EXPECT_LE(got, exact * bucket_ratio * 1.0001) << "seed " << seed << " q " << q;
      EXPECT_GE(got, exact / bucket_ratio / 1.0001) << "seed " << seed << " q " << q;
    }
  }
}

TEST(ServerLatencyStats, ConstantSamplesAndHugeValues) {
  LatencyStats stats;
  for (int i = 0; i < 1000; ++i) stats.record(1'000'000);
  EXPECT_NEAR(static_cast<double>(stats.quantile_ns(0.5)), 1e6, 1e6 * (bucket_ratio - 1));
  stats.record(std::int64_t{1} << 62);  // beyond the last bucket: clamped, never out of range
  stats.record(-5);                     // clock steps backwards: counted as 1 ns
  EXPECT_EQ(stats.count(), 1002U);
  EXPECT_EQ(stats.max_ns(), std::int64_t{1} << 62);
  EXPECT_LE(stats.quantile_ns(0.0), 2);
  stats.reset();
  EXPECT_EQ(stats.count(), 0U);
}

}  // namespace
}  // namespace markerfill::server
