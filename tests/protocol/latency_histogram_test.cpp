#include "markerfill/protocol/latency_histogram.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

namespace markerfill::protocol {
namespace {

// Relative bucket width above the exact range: 2^-sub_bucket_bits.
const double bucket_fraction = 1.0 / static_cast<double>(LatencyHistogram::sub_buckets);

TEST(LatencyHistogram, EmptyReportsZero) {
  const LatencyHistogram stats;
  EXPECT_EQ(stats.count(), 0U);
  EXPECT_EQ(stats.quantile_ns(0.5), 0);
  EXPECT_EQ(stats.to_json()["p99_ns"], 0);
  EXPECT_EQ(stats.to_json()["p999_ns"], 0);
}

TEST(LatencyHistogram, BucketsTileTheRangeWithoutGapsOrOverlap) {
  // Every bucket starts where the previous one ends, and bucket_of maps both edges right.
  // (Bucket 0 is never used: durations below 1 ns count as 1 ns.)
  for (std::size_t b = 2; b < LatencyHistogram::bucket_count; ++b) {
    const std::int64_t lower = LatencyHistogram::bucket_lower_ns(b);
    ASSERT_EQ(lower,
              LatencyHistogram::bucket_lower_ns(b - 1) + LatencyHistogram::bucket_width_ns(b - 1))
        << b;
    ASSERT_EQ(LatencyHistogram::bucket_of(lower), b);
    ASSERT_EQ(LatencyHistogram::bucket_of(lower - 1), b - 1);
  }
  EXPECT_EQ(LatencyHistogram::bucket_of(std::numeric_limits<std::int64_t>::max()),
            LatencyHistogram::bucket_count - 1);
  // Hand-checked: 1000 = 0b1111101000, e = 9, shift 4, top bits 0b111110 = 62 → 32·5 + 30.
  EXPECT_EQ(LatencyHistogram::bucket_of(1000), 190U);
  EXPECT_EQ(LatencyHistogram::bucket_lower_ns(190), 992);
  EXPECT_EQ(LatencyHistogram::bucket_width_ns(190), 16);
}

TEST(LatencyHistogram, QuantilesWithinOneBucketOfTheExactOnes) {
  for (std::uint64_t seed = 1; seed <= 40; ++seed) {
    std::mt19937_64 rng(seed);
    std::lognormal_distribution<double> dist(std::log(50'000.0), 1.0 + 0.05 * seed);
    const std::size_t n = 1 + (rng() % 5000);
    LatencyHistogram stats;
    std::vector<std::int64_t> samples;
    for (std::size_t i = 0; i < n; ++i) {
      const auto v = static_cast<std::int64_t>(std::max(1.0, dist(rng)));
      samples.push_back(v);
      stats.record(v);
    }
    std::sort(samples.begin(), samples.end());
    ASSERT_EQ(stats.count(), n);
    EXPECT_EQ(stats.max_ns(), samples.back());
    for (double q : {0.0, 0.1, 0.5, 0.9, 0.99, 0.999, 1.0}) {
      const std::size_t rank =
          std::max<std::size_t>(1, static_cast<std::size_t>(std::ceil(q * static_cast<double>(n))));
      const double exact = static_cast<double>(samples[rank - 1]);
      const double got = static_cast<double>(stats.quantile_ns(q));
      EXPECT_LE(std::abs(got - exact), exact * bucket_fraction + 1.0)
          << "seed " << seed << " q " << q;
    }
  }
}

TEST(LatencyHistogram, CountAtLeastABucketBoundIsTheExactCount) {
  for (std::uint64_t seed = 1; seed <= 20; ++seed) {
    std::mt19937_64 rng(seed);
    std::lognormal_distribution<double> dist(std::log(200'000.0), 1.5);
    std::vector<std::int64_t> samples(1 + rng() % 3000);
    LatencyHistogram stats;
    for (std::int64_t& v : samples) {
      v = static_cast<std::int64_t>(std::max(1.0, dist(rng)));
      stats.record(v);
    }
    for (std::int64_t probe : {std::int64_t{1}, std::int64_t{31}, std::int64_t{1000},
                               std::int64_t{1'000'000}, std::int64_t{2'000'000}, samples[0]}) {
      const std::int64_t bound =
          LatencyHistogram::bucket_lower_ns(LatencyHistogram::bucket_of(probe));
      const auto exact = static_cast<std::uint64_t>(std::count_if(
          samples.begin(), samples.end(), [&](std::int64_t v) { return v >= bound; }));
      EXPECT_EQ(stats.count_at_least(bound), exact) << "seed " << seed << " bound " << bound;
      EXPECT_EQ(stats.count_at_least(probe), exact) << "seed " << seed << " probe " << probe;
    }
  }
  EXPECT_EQ(LatencyHistogram{}.count_at_least(0), 0U);
}

TEST(LatencyHistogram, MergeEqualsRecordingEverythingInOne) {
  std::mt19937_64 rng(7);
  LatencyHistogram a, b, all;
  for (int i = 0; i < 3000; ++i) {
    const auto v = static_cast<std::int64_t>(rng() % 10'000'000);
    (i % 3 == 0 ? a : b).record(v);
    all.record(v);
  }
  a.merge(b);
  EXPECT_EQ(a.count(), all.count());
  EXPECT_EQ(a.max_ns(), all.max_ns());
  for (double q : {0.5, 0.99, 0.999}) EXPECT_EQ(a.quantile_ns(q), all.quantile_ns(q));
}

TEST(LatencyHistogram, ConstantSamplesAndHugeValues) {
  LatencyHistogram stats;
  for (int i = 0; i < 1000; ++i) stats.record(1'000'000);
  EXPECT_NEAR(static_cast<double>(stats.quantile_ns(0.5)), 1e6, 1e6 * bucket_fraction);
  stats.record(std::int64_t{1} << 62);  // the top octave: still in range
  stats.record(-5);                     // clock steps backwards: counted as 1 ns
  EXPECT_EQ(stats.count(), 1002U);
  EXPECT_EQ(stats.max_ns(), std::int64_t{1} << 62);
  EXPECT_LE(stats.quantile_ns(0.0), 2);
  EXPECT_EQ(stats.quantile_ns(1.0), std::int64_t{1} << 62);
  stats.reset();
  EXPECT_EQ(stats.count(), 0U);
}

}  // namespace
}  // namespace markerfill::protocol
