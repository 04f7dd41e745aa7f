#include "markerfill/protocol/latency_histogram.hpp"

#include <algorithm>
#include <bit>
#include <cmath>

namespace markerfill::protocol {

std::size_t LatencyHistogram::bucket_of(std::int64_t value_ns) {
  const auto v = static_cast<std::uint64_t>(std::max<std::int64_t>(value_ns, 1));
  if (v < static_cast<std::uint64_t>(sub_buckets)) return static_cast<std::size_t>(v);
  // v in [2^e, 2^(e+1)) with e >= sub_bucket_bits: keep the top sub_bucket_bits + 1 bits.
  const int e = std::bit_width(v) - 1;
  const int shift = e - sub_bucket_bits;
  const std::uint64_t sub = (v >> shift) - static_cast<std::uint64_t>(sub_buckets);
  return static_cast<std::size_t>(sub_buckets) * static_cast<std::size_t>(shift + 1) +
         static_cast<std::size_t>(sub);
}

std::int64_t LatencyHistogram::bucket_lower_ns(std::size_t bucket) {
  const auto b = static_cast<std::int64_t>(bucket);
  if (b < sub_buckets) return b;
  const std::int64_t shift = b / sub_buckets - 1;
  return (sub_buckets + b % sub_buckets) << shift;
}

std::int64_t LatencyHistogram::bucket_width_ns(std::size_t bucket) {
  const auto b = static_cast<std::int64_t>(bucket);
  return b < sub_buckets ? 1 : std::int64_t{1} << (b / sub_buckets - 1);
}

void LatencyHistogram::record(std::int64_t duration_ns) {
  const std::int64_t d = std::max<std::int64_t>(duration_ns, 1);
  ++buckets_[bucket_of(d)];
  ++count_;
  max_ns_ = std::max(max_ns_, d);
}

void LatencyHistogram::reset() {
  *this = LatencyHistogram{};
}

void LatencyHistogram::merge(const LatencyHistogram& other) {
  for (std::size_t b = 0; b < buckets_.size(); ++b) buckets_[b] += other.buckets_[b];
  count_ += other.count_;
  max_ns_ = std::max(max_ns_, other.max_ns_);
}

std::int64_t LatencyHistogram::quantile_ns(double q) const {
  if (count_ == 0) return 0;
  const double clamped = std::clamp(q, 0.0, 1.0);
  // The smallest bucket whose cumulative count reaches ceil(q·n) (at least the first sample).
  const auto rank = std::max<std::uint64_t>(
      1, static_cast<std::uint64_t>(std::ceil(clamped * static_cast<double>(count_))));
  std::uint64_t seen = 0;
  for (std::size_t b = 0; b < buckets_.size(); ++b) {
    seen += buckets_[b];
    if (seen >= rank) {
      return std::min(max_ns_, bucket_lower_ns(b) + bucket_width_ns(b) / 2);
    }
  }
  return max_ns_;
}

std::uint64_t LatencyHistogram::count_at_least(std::int64_t threshold_ns) const {
  std::uint64_t n = 0;
  for (std::size_t b = bucket_of(std::max<std::int64_t>(1, threshold_ns)); b < buckets_.size(); ++b)
    n += buckets_[b];
  return n;
}

nlohmann::json LatencyHistogram::to_json() const {
  return nlohmann::json{{"count", count_},
                        {"p50_ns", quantile_ns(0.5)},
                        {"p99_ns", quantile_ns(0.99)},
                        {"p999_ns", quantile_ns(0.999)},
                        {"max_ns", max_ns_}};
}

}  // namespace markerfill::protocol
