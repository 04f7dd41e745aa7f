#include "markerfill/server/admission_control.hpp"

#include <unistd.h>

#include <algorithm>
#include <limits>

#include "markerfill/protocol/status.hpp"
#include "markerfill/protocol/topic.hpp"

namespace markerfill::server {

AdmissionControl::AdmissionControl(const Config& config)
    : config_(config),
      budget_bytes_(config.memory_budget_bytes > 0 ? config.memory_budget_bytes
                                                   : default_budget_bytes()) {}

std::int64_t AdmissionControl::default_budget_bytes() {
  const long pages = ::sysconf(_SC_PHYS_PAGES);
  const long page_bytes = ::sysconf(_SC_PAGE_SIZE);
  if (pages <= 0 || page_bytes <= 0) return std::int64_t{4} << 30;
  return static_cast<std::int64_t>(pages) * page_bytes / 2;
}

std::int64_t AdmissionControl::estimate_stream_bytes(const Config& config, std::size_t markers,
                                                     double rate_hz) {
  const double d = 3.0 * static_cast<double>(markers);
  const engine::StreamingOptions options = stream_options(config, rate_hz);
  const double warmup = static_cast<double>(std::max<std::int64_t>(options.warmup_frames, 0));
  // The causal exemplar: its library of frames, and the library rows of its open gaps.
  const engine::CausalExemplarOptions& exemplar = options.exemplar;
  const double library = static_cast<double>(exemplar.library_frames);
  const double gaps =
      std::min(static_cast<double>(exemplar.max_gaps), static_cast<double>(markers));
  const double rows = library * (3.0 * exemplar.describing_markers + 3.0);
  // D² terms: the filler's moment statistics (4 D²) and a fit's working set beside them (the
  // first fit's own statistics, the moments' copies, the covariance and its reduction: 7 D²),
  // which the daemon's heap keeps at its high-water mark (keep_heap). Measured against the
  // daemon's resident growth per stream: markerfill_bench_daemon_memory.
  constexpr double d2_doubles = 11.0;
  const double bytes = 8.0 * (d2_doubles * d * d + 2.0 * warmup * d + library * d + gaps * rows) +
                       64.0 * library + double{1 << 20};
  const double cap = static_cast<double>(std::numeric_limits<std::int64_t>::max() / 2);
  return static_cast<std::int64_t>(std::min(bytes, cap));
}

Expected<void, Error> AdmissionControl::admit_metadata(std::string_view stream,
                                                       const std::string& owner,
                                                       std::size_t markers, double rate_hz,
                                                       std::size_t message_bytes,
                                                       std::int64_t now_ns) {
  const auto known = streams_.find(stream);
  if (known != streams_.end() && known->second.owner != owner) return Error{"not_stream_owner"};
  if (message_bytes > static_cast<std::size_t>(config_.max_metadata_bytes)) {
    return Error{"metadata_too_large"};
  }
  if (known == streams_.end()) {
    const auto count = streams_per_owner_.find(owner);
    if (count != streams_per_owner_.end() && count->second >= config_.max_streams_per_peer) {
      return Error{"too_many_streams_per_peer"};
    }
  }
  const std::int64_t estimate = estimate_stream_bytes(config_, markers, rate_hz);
  const std::int64_t previous = known == streams_.end() ? 0 : known->second.reserved_bytes;
  if (reserved_bytes_ - previous + estimate > budget_bytes_) return Error{"memory_budget"};

  reserved_bytes_ += estimate - previous;
  if (known == streams_.end()) {
    streams_.emplace(std::string(stream), Entry{owner, estimate, now_ns});
    ++streams_per_owner_[owner];
  } else {
    known->second.reserved_bytes = estimate;
    known->second.last_input_ns = now_ns;
  }
  return {};
}

bool AdmissionControl::allow_opening(const std::string& owner, std::int64_t now_ns) {
  const double rate = config_.max_stream_opens_per_s;
  if (rate <= 0.0) return true;
  const double burst = std::max(1.0, rate);
  // Full buckets say nothing: forget them so many short-lived peers cannot grow the map.
  constexpr std::size_t max_buckets = 4096;
  if (open_buckets_.size() >= max_buckets) {
    std::erase_if(open_buckets_, [&](const auto& entry) {
      return entry.second.tokens +
                 static_cast<double>(now_ns - entry.second.updated_ns) * 1e-9 * rate >=
             burst;
    });
  }
  auto [it, inserted] = open_buckets_.try_emplace(owner, OpenBucket{burst, now_ns});
  OpenBucket& bucket = it->second;
  if (!inserted) {
    const double elapsed_s =
        static_cast<double>(std::max<std::int64_t>(0, now_ns - bucket.updated_ns)) * 1e-9;
    bucket.tokens = std::min(burst, bucket.tokens + elapsed_s * rate);
    bucket.updated_ns = now_ns;
  }
  if (bucket.tokens < 1.0) return false;
  bucket.tokens -= 1.0;
  return true;
}

bool AdmissionControl::may_feed(std::string_view stream, std::string_view owner) const {
  const auto it = streams_.find(stream);
  return it == streams_.end() || it->second.owner == owner;
}

void AdmissionControl::touch(std::string_view stream, std::int64_t now_ns) {
  const auto it = streams_.find(stream);
  if (it != streams_.end()) it->second.last_input_ns = now_ns;
}

void AdmissionControl::release(std::string_view stream) {
  const auto it = streams_.find(stream);
  if (it == streams_.end()) return;
  reserved_bytes_ -= it->second.reserved_bytes;
  const auto count = streams_per_owner_.find(it->second.owner);
  if (count != streams_per_owner_.end() && --count->second <= 0) streams_per_owner_.erase(count);
  streams_.erase(it);
}

std::vector<std::string> AdmissionControl::idle_streams(std::int64_t now_ns) const {
  std::vector<std::string> idle;
  const std::int64_t release_ns = config_.stream_release_ms * 1'000'000;
  for (const auto& [name, entry] : streams_) {
    if (now_ns - entry.last_input_ns >= release_ns) idle.push_back(name);
  }
  return idle;
}

nlohmann::json AdmissionControl::to_json() const {
  return {{"memory_budget_bytes", budget_bytes_},
          {"memory_reserved_bytes", reserved_bytes_},
          {"peers", streams_per_owner_.size()}};
}

void publish_rejection_notice(Publisher& publisher, std::uint64_t session_id,
                              std::string_view stream, const std::string& reason,
                              const protocol::MetadataMessage& refused, std::int64_t now_ns) {
  if (!protocol::is_valid_stream_name(stream)) return;
  protocol::StatusMessage status;
  status.stream = std::string(stream);
  status.session_id = session_id;
  status.time_ns = now_ns;
  status.message = "rejected: " + reason;
  status.details = {{"rejected", reason},
                    {"metadata",
                     {{"version", refused.metadata_version},
                      {"markers", refused.marker_names.size()},
                      {"rate_hz", refused.rate_hz},
                      {"source", refused.source}}}};
  std::vector<std::byte> bytes;
  if (protocol::encode(status, bytes).ok()) {
    (void)publisher.publish(protocol::topic(stream, protocol::TopicKind::status), bytes);
  }
}

}  // namespace markerfill::server
