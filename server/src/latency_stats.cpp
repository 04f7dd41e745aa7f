#include "markerfill/server/latency_stats.hpp"

#include <algorithm>
#include <cmath>

namespace markerfill::server {

void LatencyStats::record(std::int64_t duration_ns) {
  const std::int64_t d = std::max<std::int64_t>(duration_ns, 1);
  const int last = static_cast<int>(buckets_.size()) - 1;
  const int bucket = std::min(last, static_cast<int>(std::floor(
                                        std::log2(static_cast<double>(d)) * buckets_per_octave)));
  ++buckets_[static_cast<std::size_t>(std::max(bucket, 0))];
  ++count_;
  max_ns_ = std::max(max_ns_, d);
}

void LatencyStats::reset() { *this = LatencyStats{}; }

std::int64_t LatencyStats::quantile_ns(double q) const {
  if (count_ == 0) return 0;
  const double clamped = std::clamp(q, 0.0, 1.0);
  // The smallest bucket whose cumulative count reaches ceil(q·n) (at least the first sample).
  const auto rank = std::max<std::uint64_t>(
      1, static_cast<std::uint64_t>(std::ceil(clamped * static_cast<double>(count_))));
  std::uint64_t seen = 0;
  for (std::size_t b = 0; b < buckets_.size(); ++b) {
    seen += buckets_[b];
    if (seen >= rank) {
      const double middle = std::exp2((static_cast<double>(b) + 0.5) / buckets_per_octave);
      return std::min(max_ns_, static_cast<std::int64_t>(std::llround(middle)));
    }
  }
  return max_ns_;
}

nlohmann::json LatencyStats::to_json() const {
  return nlohmann::json{{"count", count_},
                        {"p50_ns", quantile_ns(0.5)},
                        {"p99_ns", quantile_ns(0.99)},
                        {"max_ns", max_ns_}};
}

}  // namespace markerfill::server
