#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <span>
#include <string>
#include <string_view>

#include "markerfill/protocol/frame.hpp"
#include "markerfill/protocol/header.hpp"
#include "markerfill/server/publisher.hpp"

namespace markerfill::server {

// Tells the producer whose Frames / EndOfStream were rejected (stream_ended, not_stream_owner,
// unknown_stream) why: the input socket is PULL, so the answer is a Status on the stream's
// <stream>/status topic (protocol/README.md §12), at once for the first rejection of a
// (stream, reason, peer) and then at most once per interval while more arrive (and from flush).
// details: rejected (reason), peer, message_type, rejected_count (all of that key so far) and
// frame, {sequence, source_frame, capture_time_ns} of the last rejected Frame, which lets a
// producer tell its own frames from another's on the same stream.
class FrameRejectionNotices {
 public:
  // At most this many (stream, reason, peer) keys are tracked; rejections of more are counted
  // by the daemon but told no one.
  static constexpr std::size_t max_keys = 1024;

  FrameRejectionNotices(Publisher& publisher, std::uint64_t session_id,
                        std::int64_t interval_ns = 200'000'000)
      : publisher_(publisher), session_id_(session_id), interval_ns_(interval_ns) {}

  // One rejected message (its bytes; a Frame is decoded for its numbers).
  void rejected(std::string_view stream, std::string_view reason, std::string_view peer,
                protocol::MessageType type, std::span<const std::byte> message,
                std::int64_t steady_ns, std::int64_t wall_ns);
  // Publishes the rejections not told yet; entries quiet for a minute are forgotten.
  void flush(std::int64_t steady_ns, std::int64_t wall_ns);

  [[nodiscard]] std::uint64_t notices_published() const { return published_; }

 private:
  struct Entry {
    std::string stream;
    std::string reason;
    std::string peer;
    protocol::MessageType type = protocol::MessageType::frame;
    std::uint64_t count = 0;
    std::uint64_t told = 0;
    std::int64_t last_notice_ns = 0;
    std::int64_t last_rejection_ns = 0;
    bool have_frame = false;
    std::uint64_t sequence = 0;
    std::int64_t source_frame = 0;
    std::int64_t capture_time_ns = 0;
  };
  void publish(Entry& entry, std::int64_t steady_ns, std::int64_t wall_ns);

  Publisher& publisher_;
  std::uint64_t session_id_;
  std::int64_t interval_ns_;
  std::map<std::string, Entry, std::less<>> entries_;
  protocol::FrameMessage scratch_;
  std::uint64_t published_ = 0;
};

}  // namespace markerfill::server
