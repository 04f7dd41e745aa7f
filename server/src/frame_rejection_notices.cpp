#include "markerfill/server/frame_rejection_notices.hpp"

#include <nlohmann/json.hpp>
#include <vector>

#include "markerfill/protocol/status.hpp"
#include "markerfill/protocol/topic.hpp"

namespace markerfill::server {

namespace {

constexpr std::int64_t kForgetNs = 60'000'000'000;

const char* type_name(protocol::MessageType type) {
  return type == protocol::MessageType::end_of_stream ? "end_of_stream" : "frame";
}

}  // namespace

void FrameRejectionNotices::rejected(std::string_view stream, std::string_view reason,
                                     std::string_view peer, protocol::MessageType type,
                                     std::span<const std::byte> message, std::int64_t steady_ns,
                                     std::int64_t wall_ns) {
  if (!protocol::is_valid_stream_name(stream)) return;
  std::string key;
  key.reserve(stream.size() + reason.size() + peer.size() + 2);
  key.append(stream).append(1, '\n').append(reason).append(1, '\n').append(peer);
  auto it = entries_.find(key);
  if (it == entries_.end()) {
    if (entries_.size() >= max_keys) flush(steady_ns, wall_ns);  // forgets the quiet ones
    if (entries_.size() >= max_keys) return;
    Entry entry;
    entry.stream = std::string(stream);
    entry.reason = std::string(reason);
    entry.peer = std::string(peer);
    it = entries_.emplace(std::move(key), std::move(entry)).first;
  }
  Entry& entry = it->second;
  ++entry.count;
  entry.type = type;
  entry.last_rejection_ns = steady_ns;
  if (type == protocol::MessageType::frame) {
    entry.have_frame = protocol::decode_frame_into(message, scratch_).ok();
    if (entry.have_frame) {
      entry.sequence = scratch_.sequence;
      entry.source_frame = scratch_.source_frame;
      entry.capture_time_ns = scratch_.capture_time_ns;
    }
  } else {
    entry.have_frame = false;
  }
  if (entry.told == 0 || steady_ns - entry.last_notice_ns >= interval_ns_) {
    publish(entry, steady_ns, wall_ns);
  }
}

void FrameRejectionNotices::flush(std::int64_t steady_ns, std::int64_t wall_ns) {
  for (auto it = entries_.begin(); it != entries_.end();) {
    Entry& entry = it->second;
    if (entry.count > entry.told) publish(entry, steady_ns, wall_ns);
    if (steady_ns - entry.last_rejection_ns >= kForgetNs) {
      it = entries_.erase(it);
    } else {
      ++it;
    }
  }
}

void FrameRejectionNotices::publish(Entry& entry, std::int64_t steady_ns, std::int64_t wall_ns) {
  protocol::StatusMessage status;
  status.stream = entry.stream;
  status.session_id = session_id_;
  status.time_ns = wall_ns;
  status.message = "rejected: " + entry.reason + " (" + std::to_string(entry.count) + " " +
                   type_name(entry.type) + (entry.count == 1 ? "" : "s") + " from " +
                   (entry.peer.empty() ? std::string("an unknown peer") : entry.peer) + ")";
  status.details = {{"rejected", entry.reason},
                    {"peer", entry.peer},
                    {"message_type", type_name(entry.type)},
                    {"rejected_count", entry.count}};
  if (entry.have_frame) {
    status.details["frame"] = {{"sequence", entry.sequence},
                               {"source_frame", entry.source_frame},
                               {"capture_time_ns", entry.capture_time_ns}};
  }
  std::vector<std::byte> bytes;
  if (protocol::encode(status, bytes).ok()) {
    (void)publisher_.publish(protocol::topic(entry.stream, protocol::TopicKind::status), bytes);
    ++published_;
  }
  entry.told = entry.count;
  entry.last_notice_ns = steady_ns;
}

}  // namespace markerfill::server
