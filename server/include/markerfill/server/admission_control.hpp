#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "markerfill/common/expected.hpp"
#include "markerfill/protocol/metadata.hpp"
#include "markerfill/server/config.hpp"
#include "markerfill/server/publisher.hpp"

namespace markerfill::server {

// Who may open, feed and end which stream, and whether a stream's model fits: stream owners,
// per-peer stream counts, the global memory budget and idle release. The daemon asks before a
// stream's model is allocated; everything here is bookkeeping, no sockets.
class AdmissionControl {
 public:
  explicit AdmissionControl(const Config& config);

  // Estimated peak bytes of one stream, fits included: the refit statistics and a fit's working
  // set are O(D²) for D = 3·markers (11 D×D double matrices), plus two copies of the warm-up
  // buffer (warmup frames × D doubles), the nearest-pose library and its open gaps, and 1 MiB.
  [[nodiscard]] static std::int64_t estimate_stream_bytes(const Config& config, std::size_t markers,
                                                          double rate_hz);
  // Half the machine's physical memory (sysconf), or 4 GiB when it cannot be read.
  [[nodiscard]] static std::int64_t default_budget_bytes();

  // Metadata from `owner` for `stream` (of `message_bytes`): std::nullopt when accepted (the
  // stream's estimate is then reserved; a known stream's previous estimate is replaced), else
  // the rejection reason: not_stream_owner, metadata_too_large, too_many_streams_per_peer,
  // memory_budget.
  [[nodiscard]] Expected<void, Error> admit_metadata(std::string_view stream,
                                                     const std::string& owner, std::size_t markers,
                                                     double rate_hz, std::size_t message_bytes,
                                                     std::int64_t now_ns);
  // A stream opening (a new filler) by `owner` now: true when its rate allows (a token bucket
  // of max_stream_opens_per_s, as many in a burst; 0 = no limit), and the opening is counted.
  [[nodiscard]] bool allow_opening(const std::string& owner, std::int64_t now_ns);
  // Frames and end-of-stream: only the owner of a known stream may send them.
  [[nodiscard]] bool may_feed(std::string_view stream, std::string_view owner) const;
  [[nodiscard]] bool admitted(std::string_view stream) const { return streams_.contains(stream); }
  // Input for the stream arrived now (it is not idle).
  void touch(std::string_view stream, std::int64_t now_ns);
  // Frees the stream's slot, its peer count and its memory reservation.
  void release(std::string_view stream);
  // Streams with no input for stream_release_ms.
  [[nodiscard]] std::vector<std::string> idle_streams(std::int64_t now_ns) const;

  [[nodiscard]] std::int64_t budget_bytes() const { return budget_bytes_; }
  [[nodiscard]] std::int64_t reserved_bytes() const { return reserved_bytes_; }
  [[nodiscard]] std::size_t streams() const { return streams_.size(); }
  [[nodiscard]] nlohmann::json to_json() const;

 private:
  struct Entry {
    std::string owner;
    std::int64_t reserved_bytes = 0;
    std::int64_t last_input_ns = 0;
  };

  const Config& config_;
  std::int64_t budget_bytes_;
  std::int64_t reserved_bytes_ = 0;
  std::map<std::string, Entry, std::less<>> streams_;
  std::map<std::string, std::int64_t, std::less<>> streams_per_owner_;
  struct OpenBucket {
    double tokens = 0.0;
    std::int64_t updated_ns = 0;
  };
  std::map<std::string, OpenBucket, std::less<>> open_buckets_;
};

// Tells `stream`'s subscribers that its metadata was refused: a Status on <stream>/status with
// message "rejected: REASON" and details {"rejected": REASON, "metadata": {"version",
// "markers", "rate_hz", "source"}} of the refused Metadata (what `markerfill replay` waits for
// to report the rejection and exit non-zero, when the metadata is the one it sent: another
// producer's refused metadata on the same stream name does not stop it).
void publish_rejection_notice(Publisher& publisher, std::uint64_t session_id,
                              std::string_view stream, const std::string& reason,
                              const protocol::MetadataMessage& refused, std::int64_t now_ns);

}  // namespace markerfill::server
