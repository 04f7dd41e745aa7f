#pragma once

#include <array>
#include <cstdint>

#include <nlohmann/json.hpp>

namespace markerfill::server {

// Quantiles of non-negative durations in a fixed log-scale histogram: constant memory, O(1)
// record. Bucket b covers [2^(b/8), 2^((b+1)/8)) ns, so a quantile is within 9 % (one bucket)
// of the true value; everything at or above 2^40 ns (18 min) lands in the last bucket.
class LatencyStats {
 public:
  void record(std::int64_t duration_ns);
  void reset();

  [[nodiscard]] std::uint64_t count() const { return count_; }
  [[nodiscard]] std::int64_t max_ns() const { return max_ns_; }
  // The geometric middle of the bucket holding quantile q ∈ [0, 1]; 0 when empty.
  [[nodiscard]] std::int64_t quantile_ns(double q) const;

  // {"count", "p50_ns", "p99_ns", "max_ns"}.
  [[nodiscard]] nlohmann::json to_json() const;

  static constexpr int buckets_per_octave = 8;
  static constexpr int octaves = 40;

 private:
  std::array<std::uint64_t, buckets_per_octave * octaves> buckets_{};
  std::uint64_t count_ = 0;
  std::int64_t max_ns_ = 0;
};

}  // namespace markerfill::server
