#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>

namespace markerfill::protocol {

// Quantiles of non-negative durations in a fixed log-linear ("HDR-style") histogram: constant
// memory, O(1) record (bit arithmetic, no logarithm). Values below 2^sub_bucket_bits ns are
// exact; above, each power of two is split into 2^sub_bucket_bits equal buckets, so a reported
// quantile is within 2^-sub_bucket_bits (3.1 %) of the true sample above it. Negative
// durations (a clock step) count as 1 ns. The JSON summary is what Status messages carry
// under "latency" (protocol/README.md §6).
class LatencyHistogram {
 public:
  static constexpr int sub_bucket_bits = 5;
  static constexpr std::int64_t sub_buckets = std::int64_t{1} << sub_bucket_bits;
  // Exact values 0..sub_buckets-1, then sub_buckets per octave up to 2^63.
  static constexpr std::size_t bucket_count =
      static_cast<std::size_t>(sub_buckets) * static_cast<std::size_t>(64 - sub_bucket_bits);

  void record(std::int64_t duration_ns);
  void reset();
  // Adds every sample of `other` (same bucket layout).
  void merge(const LatencyHistogram& other);

  [[nodiscard]] std::uint64_t count() const { return count_; }
  [[nodiscard]] std::int64_t max_ns() const { return max_ns_; }
  // The middle of the bucket holding quantile q ∈ [0, 1] (clamped to max_ns); 0 when empty.
  [[nodiscard]] std::int64_t quantile_ns(double q) const;
  // Samples in the bucket holding threshold_ns and above: exact when threshold_ns is a bucket's
  // lower bound, else it may count samples up to one bucket (3.1 %) below the threshold.
  [[nodiscard]] std::uint64_t count_at_least(std::int64_t threshold_ns) const;

  // {"count", "p50_ns", "p99_ns", "p999_ns", "max_ns"}.
  [[nodiscard]] nlohmann::json to_json() const;

  // Bucket of a value and the [lower, upper) range of a bucket, exposed for tests.
  [[nodiscard]] static std::size_t bucket_of(std::int64_t value_ns);
  [[nodiscard]] static std::int64_t bucket_lower_ns(std::size_t bucket);
  [[nodiscard]] static std::int64_t bucket_width_ns(std::size_t bucket);

 private:
  std::array<std::uint64_t, bucket_count> buckets_{};
  std::uint64_t count_ = 0;
  std::int64_t max_ns_ = 0;
};

}  // namespace markerfill::protocol
