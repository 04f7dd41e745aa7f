#include "redis_streams.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <thread>

#include "markerfill/protocol/end_of_stream.hpp"
#include "markerfill/protocol/frame.hpp"
#include "markerfill/protocol/header.hpp"
#include "markerfill/redis/fleet.hpp"

namespace markerfill::clients {
namespace {

using Clock = std::chrono::steady_clock;

std::string_view as_text(const std::vector<std::byte>& bytes) {
  return {reinterpret_cast<const char*>(bytes.data()), bytes.size()};
}

// One producer connection that reconnects (with backoff, up to timeout_ms) when Redis goes.
class RedisAppender {
 public:
  RedisAppender(redis::RedisEndpoint endpoint, std::string key, std::string max_len,
                long timeout_ms)
      : endpoint_(std::move(endpoint)),
        key_(std::move(key)),
        max_len_(std::move(max_len)),
        timeout_ms_(timeout_ms) {}

  // Connects (waiting up to timeout_ms); the error line when Redis never answered.
  std::optional<std::string> connect() {
    const Clock::time_point give_up = Clock::now() + std::chrono::milliseconds(timeout_ms_);
    int backoff_ms = 50;
    while (true) {
      Expected<redis::RedisClient, redis::RedisError> client =
          redis::RedisClient::connect(endpoint_, 1000, 2000);
      if (client) {
        client_.emplace(std::move(client).value());
        return std::nullopt;
      }
      if (Clock::now() >= give_up || interrupted()) return client.error().message;
      std::this_thread::sleep_for(std::chrono::milliseconds(backoff_ms));
      backoff_ms = std::min(backoff_ms * 2, 1000);
    }
  }

  void queue(const std::vector<std::byte>& bytes) { pending_.push_back(bytes); }
  [[nodiscard]] std::size_t queued() const { return pending_.size(); }

  // XADDs everything queued (one pipeline); on a lost connection reconnects and sends again.
  // The error line when Redis stayed away for timeout_ms.
  std::optional<std::string> send(std::string_view stream) {
    while (!pending_.empty()) {
      if (!client_) {
        if (std::optional<std::string> error = connect()) return error;
        ++reconnects_;
      }
      client_->append({"SADD", redis::streams_key, stream});
      for (const std::vector<std::byte>& bytes : pending_) {
        client_->append(
            {"XADD", key_, "MAXLEN", "~", max_len_, "*", redis::message_field, as_text(bytes)});
      }
      Expected<std::vector<redis::Reply>, redis::RedisError> replies = client_->flush();
      if (!replies) {
        client_.reset();
        continue;
      }
      for (const redis::Reply& reply : *replies) {
        if (reply.is_error()) return "Redis refused an entry of " + key_ + ": " + reply.text;
      }
      pending_.clear();
    }
    return std::nullopt;
  }
  [[nodiscard]] long reconnects() const { return reconnects_; }

 private:
  redis::RedisEndpoint endpoint_;
  std::string key_;
  std::string max_len_;
  long timeout_ms_;
  std::optional<redis::RedisClient> client_;
  std::vector<std::vector<std::byte>> pending_;
  long reconnects_ = 0;
};

}  // namespace

int replay_to_redis(const RedisReplay& replay) {
  const char* const me = "markerfill replay";
  Expected<redis::RedisEndpoint, Error> endpoint = redis::parse_redis_url(replay.url);
  if (!endpoint) {
    std::fprintf(stderr, "%s: %s\n", me, endpoint.error().message.c_str());
    return 2;
  }
  std::vector<std::byte> metadata_bytes;
  if (!protocol::encode(replay.metadata, metadata_bytes).ok()) {
    std::fprintf(stderr, "%s: cannot encode the metadata\n", me);
    return 1;
  }
  const std::int64_t max_len =
      replay.max_len > 0
          ? replay.max_len
          : static_cast<std::int64_t>(std::ceil(std::max(replay.metadata.rate_hz, 1.0) * 600.0));
  RedisAppender appender(*endpoint, redis::input_key(replay.stream), std::to_string(max_len),
                         replay.timeout_ms);
  install_interrupt_handlers();
  if (std::optional<std::string> error = appender.connect()) {
    std::fprintf(stderr, "%s: %s\n", me, error->c_str());
    return 1;
  }
  auto unreachable = [&](const std::string& error) {
    std::fprintf(stderr, "%s: %s\n", me, error.c_str());
    return 1;
  };

  const Clock::time_point start = Clock::now();
  const auto metadata_period = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(replay.metadata_period_s));
  appender.queue(metadata_bytes);
  Clock::time_point next_metadata = start + metadata_period;

  const auto frame_count = static_cast<std::ptrdiff_t>(replay.positions_mm.rows());
  const auto marker_count = static_cast<std::ptrdiff_t>(replay.positions_mm.cols() / 3);
  protocol::FrameMessage frame;
  frame.stream = replay.stream;
  frame.metadata_version = replay.metadata.metadata_version;
  frame.positions_mm.resize(static_cast<std::size_t>(3 * marker_count));
  frame.states.resize(static_cast<std::size_t>(marker_count));
  std::vector<std::byte> frame_bytes;
  std::uint64_t sent = 0;
  std::int64_t last_source_frame = 0;
  long passes_done = 0;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  // Unpaced, frames go in pipelines of this many; paced, each goes when it is due.
  constexpr std::size_t batch = 256;

  while (!interrupted() && (replay.passes == 0 || passes_done < replay.passes) && frame_count > 0) {
    for (std::ptrdiff_t t = 0; t < frame_count && !interrupted(); ++t) {
      if (replay.rate_hz > 0.0) {
        const auto due = std::chrono::duration_cast<Clock::duration>(
            std::chrono::duration<double>(static_cast<double>(sent) / replay.rate_hz));
        std::this_thread::sleep_until(start + due);
      }
      const Clock::time_point now = Clock::now();
      if (now >= next_metadata) {
        appender.queue(metadata_bytes);
        while (next_metadata <= now) next_metadata += metadata_period;
      }
      for (std::ptrdiff_t m = 0; m < marker_count; ++m) {
        const bool observed = engine::marker_observed(replay.positions_mm, t, m);
        frame.states[static_cast<std::size_t>(m)] =
            observed ? protocol::MarkerState::observed : protocol::MarkerState::missing;
        for (int axis = 0; axis < 3; ++axis) {
          frame.positions_mm[static_cast<std::size_t>(3 * m + axis)] =
              observed ? replay.positions_mm(t, 3 * m + axis) : nan;
        }
      }
      frame.sequence = sent;
      frame.source_frame = replay.first_frame + t;
      frame.capture_time_ns = unix_time_ns();
      if (!protocol::encode(frame, frame_bytes).ok()) {
        std::fprintf(stderr, "%s: cannot encode frame %lld\n", me,
                     static_cast<long long>(frame.source_frame));
        return 1;
      }
      appender.queue(frame_bytes);
      ++sent;
      last_source_frame = frame.source_frame;
      if (replay.rate_hz > 0.0 || appender.queued() >= batch) {
        if (std::optional<std::string> error = appender.send(replay.stream)) {
          return unreachable(*error);
        }
      }
    }
    ++passes_done;
  }
  protocol::EndOfStreamMessage end;
  end.stream = replay.stream;
  end.frame_count = sent;
  end.last_source_frame = last_source_frame;
  std::vector<std::byte> end_bytes;
  if (!protocol::encode(end, end_bytes).ok()) {
    std::fprintf(stderr, "%s: cannot encode end-of-stream\n", me);
    return 1;
  }
  appender.queue(end_bytes);
  if (std::optional<std::string> error = appender.send(replay.stream)) return unreachable(*error);
  if (!replay.quiet) {
    std::fprintf(stderr,
                 "markerfill replay: %llu frames of stream '%s' to %s (key %s) at %s, %ld "
                 "reconnects\n",
                 static_cast<unsigned long long>(sent), replay.stream.c_str(), replay.url.c_str(),
                 redis::input_key(replay.stream).c_str(), replay.pacing_text.c_str(),
                 appender.reconnects());
  }
  return 0;
}

RedisSubscription::RedisSubscription(redis::RedisEndpoint endpoint, std::string stream,
                                     protocol::TopicKind topic)
    : endpoint_(std::move(endpoint)),
      stream_(std::move(stream)),
      topic_(protocol::topic(stream_, topic)),
      meta_topic_(protocol::topic(stream_, protocol::TopicKind::meta)),
      frames_key_(redis::output_key(stream_, protocol::to_string(topic))),
      meta_key_(redis::output_key(stream_, "meta")) {}

Expected<RedisSubscription, Error> RedisSubscription::open(const std::string& url,
                                                           const std::string& stream,
                                                           protocol::TopicKind topic) {
  Expected<redis::RedisEndpoint, Error> endpoint = redis::parse_redis_url(url);
  if (!endpoint) return endpoint.error();
  RedisSubscription subscription(*endpoint, stream, topic);
  Expected<redis::RedisClient, redis::RedisError> client =
      redis::RedisClient::connect(*endpoint, 1000, 2000);
  if (!client) return Error{client.error().message};
  subscription.client_.emplace(std::move(client).value());
  return subscription;
}

bool RedisSubscription::fetch(int block_ms) {
  if (!client_) {
    Expected<redis::RedisClient, redis::RedisError> client =
        redis::RedisClient::connect(endpoint_, 500, 2000);
    if (!client) {
      std::this_thread::sleep_for(std::chrono::milliseconds(block_ms));
      return false;
    }
    client_.emplace(std::move(client).value());
  }
  const std::string block = std::to_string(block_ms);
  client_->set_timeout_ms(block_ms + 2000);
  Expected<redis::Reply, redis::RedisError> reply =
      client_->command({"XREAD", "COUNT", "1024", "BLOCK", block, "STREAMS", meta_key_, frames_key_,
                        meta_id_, frames_id_});
  if (!reply) {
    client_.reset();  // resumes from the IDs already seen on the next connection
    return false;
  }
  // Metadata first: a frame never names a model version published after it.
  std::vector<std::pair<std::string, std::vector<redis::StreamEntry>>> streams =
      redis::parse_xread(*reply);
  std::sort(streams.begin(), streams.end(), [&](const auto& a, const auto& b) {
    return (a.first == meta_key_) > (b.first == meta_key_);
  });
  for (auto& [key, entries] : streams) {
    const bool meta = key == meta_key_;
    for (redis::StreamEntry& entry : entries) {
      (meta ? meta_id_ : frames_id_) = entry.id;
      const std::string* bytes = entry.field(redis::message_field);
      if (bytes == nullptr) continue;
      PublishedMessage& message = ready_.emplace_back();
      const auto* data = reinterpret_cast<const std::byte*>(bytes->data());
      message.payload.assign(data, data + bytes->size());
      const protocol::DecodeResult<protocol::MessageHeader> header =
          protocol::peek_header(message.payload);
      message.topic = header ? protocol::publish_topic(*header) : (meta ? meta_topic_ : topic_);
    }
  }
  return !ready_.empty();
}

ReceiveOutcome RedisSubscription::receive(std::optional<Clock::time_point> deadline,
                                          PublishedMessage& out) {
  while (true) {
    if (next_ < ready_.size()) {
      out = std::move(ready_[next_++]);
      return ReceiveOutcome::message;
    }
    ready_.clear();
    next_ = 0;
    if (interrupted()) return ReceiveOutcome::interrupted;
    if (deadline && Clock::now() >= *deadline) return ReceiveOutcome::timed_out;
    fetch(receive_slice_ms);
  }
}

}  // namespace markerfill::clients
