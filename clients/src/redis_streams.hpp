#pragma once

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "markerfill/common/expected.hpp"
#include "markerfill/engine/types.hpp"
#include "markerfill/protocol/metadata.hpp"
#include "markerfill/protocol/topic.hpp"
#include "markerfill/redis/redis_client.hpp"
#include "stream_support.hpp"

namespace markerfill::clients {

// `replay --to redis://HOST:PORT`: the recording as entries of markerfill:in:<stream>.
struct RedisReplay {
  std::string url;
  std::string stream;
  protocol::MetadataMessage metadata;
  engine::FrameMatrix positions_mm;  // frames × 3·markers, NaN where missing
  std::int64_t first_frame = 0;
  double rate_hz = 0.0;  // pacing; 0 = as fast as Redis takes them
  std::string pacing_text;
  long passes = 1;  // 0 = until interrupted
  double metadata_period_s = 1.0;
  long timeout_ms = 5000;    // Redis unreachable this long (at start or mid-run) is an error
  std::int64_t max_len = 0;  // MAXLEN ~ of the input stream; 0 = 10 min of frames
  bool quiet = false;
};

// Appends Metadata, every frame and EndOfStream (one entry each, the wire bytes as field "m",
// IDs chosen by Redis); reconnects and resends while Redis is away for less than timeout_ms.
// Exit codes as replay: 0, 1 (Redis unreachable), 2 (usage).
int replay_to_redis(const RedisReplay& replay);

// `record --from redis://HOST:PORT`: reads markerfill:out:<stream>:<topic> and its :meta
// stream with XREAD BLOCK from the last ID seen, so a lost connection resumes where it stopped.
class RedisSubscription {
 public:
  [[nodiscard]] static Expected<RedisSubscription, Error> open(const std::string& url,
                                                               const std::string& stream,
                                                               protocol::TopicKind topic);
  // The next message as the daemon's XPUB would have carried it ([topic, payload]).
  ReceiveOutcome receive(std::optional<std::chrono::steady_clock::time_point> deadline,
                         PublishedMessage& out);

 private:
  RedisSubscription(redis::RedisEndpoint endpoint, std::string stream, protocol::TopicKind topic);
  bool fetch(int block_ms);

  redis::RedisEndpoint endpoint_;
  std::optional<redis::RedisClient> client_;
  std::string stream_;
  std::string topic_;       // e.g. "walk/smoothed"
  std::string meta_topic_;  // "walk/meta"
  std::string frames_key_;
  std::string meta_key_;
  std::string frames_id_ = "0-0";
  std::string meta_id_ = "0-0";
  std::vector<PublishedMessage> ready_;
  std::size_t next_ = 0;
};

}  // namespace markerfill::clients
