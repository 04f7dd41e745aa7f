#include "markerfill/server/redis_worker.hpp"

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <csignal>
#include <future>
#include <nlohmann/json.hpp>
#include <random>
#include <thread>

#include "markerfill/protocol/header.hpp"
#include "markerfill/protocol/topic.hpp"
#include "markerfill/redis/fleet.hpp"
#include "markerfill/server/clock.hpp"

namespace markerfill::server {
namespace {

std::atomic<bool> signal_stop{false};

extern "C" void on_stop_signal(int /*signal*/) {
  signal_stop.store(true);
}

void install_stop_handlers() {
  struct sigaction action {};
  action.sa_handler = on_stop_signal;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESTART;
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

// Only the owner may renew or drop a lease (compare and act in one step on the server).
constexpr std::string_view renew_script =
    "if redis.call('get',KEYS[1])==ARGV[1] then return redis.call('pexpire',KEYS[1],ARGV[2]) "
    "else return 0 end";
constexpr std::string_view release_script =
    "if redis.call('get',KEYS[1])==ARGV[1] then return redis.call('del',KEYS[1]) else return 0 "
    "end";

// Every owner of a stream gives its output the same session id, so a consumer sees one
// session across takeovers (the output sequence numbers continue too: see Owned).
std::uint64_t fleet_session_id(std::string_view stream) {
  std::uint64_t hash = 14695981039346656037ULL;
  for (char c : stream) {
    hash ^= static_cast<unsigned char>(c);
    hash *= 1099511628211ULL;
  }
  return hash == 0 ? 1 : hash;
}

// The greatest stream ID before `id`, so an exclusive XREAD start includes `id` itself.
std::string id_before(std::string_view id) {
  const std::optional<std::pair<std::uint64_t, std::uint64_t>> parsed = redis::parse_stream_id(id);
  if (!parsed || (parsed->first == 0 && parsed->second == 0)) return "0-0";
  if (parsed->second > 0) {
    return std::to_string(parsed->first) + "-" + std::to_string(parsed->second - 1);
  }
  return std::to_string(parsed->first - 1) + "-18446744073709551615";
}

std::uint64_t id_ms(std::string_view id) {
  const std::optional<std::pair<std::uint64_t, std::uint64_t>> parsed = redis::parse_stream_id(id);
  return parsed ? parsed->first : 0;
}

std::string default_worker_name() {
  char host[256] = {};
  if (gethostname(host, sizeof host - 1) != 0) host[0] = '\0';
  std::random_device random;
  const unsigned tag = random() & 0xFFFFU;
  char suffix[16];
  std::snprintf(suffix, sizeof suffix, "%04x", tag);
  std::string name = std::string(host[0] != '\0' ? host : "worker") + "-" +
                     std::to_string(getpid()) + "-" + suffix;
  return name;
}

}  // namespace

// Where a StreamProcessor's messages go in fleet mode: XADDs queued on the worker, the frame
// topics under the ID of the input entry they answer.
class RedisWorker::OutputPublisher final : public Publisher {
 public:
  OutputPublisher(RedisWorker& worker, Owned& owned) : worker_(worker), owned_(owned) {}
  bool publish(std::string_view topic, std::span<const std::byte> payload) override;

 private:
  RedisWorker& worker_;
  Owned& owned_;
};

struct RedisWorker::Owned final : protocol::MessageHandler {
  std::string stream;
  std::unique_ptr<OutputPublisher> publisher;
  std::unique_ptr<StreamProcessor> processor;
  std::string read_from = "0-0";  // XREAD start (exclusive): the last entry processed
  std::string epoch_start_id;     // the Metadata entry that opened the model in use
  std::vector<std::byte> metadata_bytes;
  std::uint64_t frames_processed = 0;  // of the epoch
  std::uint64_t frames_since_checkpoint = 0;
  std::uint64_t checkpoint_every = 240;
  std::string entry_id;                  // the entry being processed
  std::deque<std::string> smoothed_ids;  // input IDs of accepted frames not yet smoothed
  // A takeover re-processes input whose outputs exist: those up to these IDs are not sent
  // again (Redis would refuse them anyway).
  std::string live_written_through = "0-0";
  std::string smoothed_written_through = "0-0";
  std::string caught_up_at;  // last input ID of the checkpoint (catch-up ends there)
  bool catching_up = false;
  std::int64_t claimed_steady_ns = 0;
  std::optional<std::int64_t> ended_steady_ns;
  std::string newest_input_id;  // for the lag in the status
  RedisWorker* worker = nullptr;

  bool wants(const protocol::MessageHeader& header) override { return header.stream == stream; }
  void on_metadata(const protocol::MessageHeader& /*header*/,
                   protocol::MetadataMessage& metadata) override {
    if (!processor || processor->needs_new_filler(metadata)) {
      epoch_start_id = entry_id;
      frames_processed = 0;
      smoothed_ids.clear();
    }
    metadata.stream = stream;
    std::vector<std::byte> bytes;
    if (protocol::encode(metadata, bytes).ok()) metadata_bytes = std::move(bytes);
    ended_steady_ns.reset();
    if (metadata.rate_hz > 0.0) {
      checkpoint_every = static_cast<std::uint64_t>(std::max(1.0, std::round(metadata.rate_hz)));
    }
    processor->on_metadata(metadata);
  }
  void on_frame(const protocol::MessageHeader& /*header*/, protocol::FrameMessage& frame) override {
    const std::uint64_t accepted = processor->counters().frames_accepted;
    smoothed_ids.push_back(entry_id);
    processor->on_frame(frame, Timestamp::now());
    if (processor->counters().frames_accepted == accepted) {
      smoothed_ids.pop_back();
      return;
    }
    ++frames_processed;
    ++frames_since_checkpoint;
  }
  void on_end_of_stream(const protocol::MessageHeader& /*header*/,
                        protocol::EndOfStreamMessage& eos) override {
    processor->on_end_of_stream(eos);
    smoothed_ids.clear();
    ended_steady_ns = steady_time_ns();
  }
  void on_malformed(const protocol::MessageHeader* /*header*/,
                    protocol::DecodeError error) override {
    processor->on_malformed(error);
  }
};

bool RedisWorker::OutputPublisher::publish(std::string_view topic,
                                           std::span<const std::byte> payload) {
  const std::optional<protocol::ParsedTopic> parsed = protocol::parse_topic(topic);
  if (!parsed) return false;
  const std::string_view value(reinterpret_cast<const char*>(payload.data()), payload.size());
  const std::string field(redis::message_field);
  auto xadd = [&](std::string_view kind, const std::string& id) {
    worker_.outbound_.push_back({"XADD", redis::output_key(owned_.stream, kind), "MAXLEN", "~",
                                 worker_.max_len_, id, field, std::string(value)});
  };
  switch (parsed->kind) {
    case protocol::TopicKind::live:
      if (redis::stream_id_less(owned_.live_written_through, owned_.entry_id)) {
        xadd("live", owned_.entry_id);
      }
      return true;
    case protocol::TopicKind::smoothed: {
      if (owned_.smoothed_ids.empty()) return false;
      const std::string id = std::move(owned_.smoothed_ids.front());
      owned_.smoothed_ids.pop_front();
      if (redis::stream_id_less(owned_.smoothed_written_through, id)) xadd("smoothed", id);
      return true;
    }
    case protocol::TopicKind::eos:
      if (redis::stream_id_less(owned_.live_written_through, owned_.entry_id)) {
        xadd("live", owned_.entry_id);
      }
      if (redis::stream_id_less(owned_.smoothed_written_through, owned_.entry_id)) {
        xadd("smoothed", owned_.entry_id);
      }
      return true;
    case protocol::TopicKind::meta:
      worker_.outbound_.push_back({"XADD", redis::output_key(owned_.stream, "meta"), "MAXLEN", "~",
                                   "1000", "*", field, std::string(value)});
      return true;
    case protocol::TopicKind::status:
      worker_.outbound_.push_back(
          {"SET", redis::output_key(owned_.stream, "status"), std::string(value)});
      return true;
    case protocol::TopicKind::daemon_status:
      return true;
  }
  return true;
}

RedisWorker::RedisWorker(Config config, redis::RedisEndpoint endpoint)
    : config_(std::move(config)),
      endpoint_(std::move(endpoint)),
      name_(config_.worker_name.empty() ? default_worker_name() : config_.worker_name),
      lease_ms_(config_.lease_ms) {
  // The output must be a function of the input entries alone, whoever computes it: fits are
  // waited for at their swap frame and no idle flush smooths frames early.
  config_.never_block = false;
  config_.idle_timeout_ms = std::int64_t{1} << 40;
}

RedisWorker::~RedisWorker() = default;

Expected<void, Error> RedisWorker::connect() {
  Expected<redis::RedisClient, redis::RedisError> client = redis::RedisClient::connect(
      endpoint_, 1000, static_cast<int>(std::max<std::int64_t>(1000, lease_ms_)));
  if (!client) return Error{client.error().message};
  Expected<redis::Reply, redis::RedisError> pong = client->command({"PING"});
  if (!pong || pong->is_error()) {
    return Error{"Redis at " + endpoint_.host + ":" + std::to_string(endpoint_.port) +
                 " does not answer PING" + (pong ? ": " + pong->text : "")};
  }
  client_.emplace(std::move(client).value());
  return {};
}

void RedisWorker::connection_lost(const std::string& what) {
  if (!client_) return;
  client_.reset();
  ++counters_.redis_losses;
  disconnected_since_ns_ = steady_time_ns();
  backoff_ms_ = 50;
  next_retry_ns_ = disconnected_since_ns_;
  spdlog::warn("Redis lost ({}); keeping {} streams in memory and retrying with backoff", what,
               owned_.size());
}

bool RedisWorker::reconnect() {
  const std::int64_t now = steady_time_ns();
  if (now < next_retry_ns_) return false;
  Expected<redis::RedisClient, redis::RedisError> client = redis::RedisClient::connect(
      endpoint_, 500, static_cast<int>(std::max<std::int64_t>(1000, lease_ms_)));
  if (!client) {
    next_retry_ns_ = now + backoff_ms_ * 1'000'000;
    backoff_ms_ = std::min<std::int64_t>(backoff_ms_ * 2, 2000);
    return false;
  }
  client_.emplace(std::move(client).value());
  ++counters_.reconnects;
  spdlog::info("Redis back after {:.1f} s; re-taking the leases of {} streams",
               static_cast<double>(now - disconnected_since_ns_) * 1e-9, owned_.size());
  if (!reacquire_leases() || !flush_outputs()) return false;
  next_maintain_ns_ = 0;
  return true;
}

bool RedisWorker::reacquire_leases() {
  std::vector<std::string> names;
  for (const auto& [stream, owned] : owned_) {
    names.push_back(stream);
    client_->append(
        {"SET", redis::owner_key(stream), name_, "NX", "PX", std::to_string(lease_ms_)});
    client_->append({"GET", redis::owner_key(stream)});
    client_->append({"SADD", redis::streams_key, stream});
  }
  Expected<std::vector<redis::Reply>, redis::RedisError> replies = client_->flush();
  if (!replies) {
    connection_lost(replies.error().message);
    return false;
  }
  for (std::size_t i = 0; i < names.size(); ++i) {
    const redis::Reply& owner = (*replies)[3 * i + 1];
    if (owner.text != name_) {
      spdlog::warn("stream {}: taken by {} while Redis was away; dropping it", names[i],
                   owner.text);
      ++counters_.leases_lost;
      owned_.erase(names[i]);
    }
  }
  return true;
}

bool RedisWorker::flush_outputs() {
  if (outbound_.empty()) return true;
  if (!client_) return false;
  std::vector<std::string_view> args;
  for (const std::vector<std::string>& command : outbound_) {
    args.assign(command.begin(), command.end());
    client_->append(args);
  }
  Expected<std::vector<redis::Reply>, redis::RedisError> replies = client_->flush();
  if (!replies) {
    // Kept: sent again after the reconnect (what Redis already took is refused then).
    connection_lost(replies.error().message);
    return false;
  }
  for (std::size_t i = 0; i < replies->size(); ++i) {
    const redis::Reply& reply = (*replies)[i];
    if (!reply.is_error()) {
      ++counters_.outputs_written;
    } else if (reply.text.find("equal or smaller") != std::string::npos) {
      ++counters_.duplicates_refused;
    } else {
      ++counters_.output_errors;
      if (counters_.output_errors <= 10) spdlog::warn("Redis refused an output: {}", reply.text);
    }
  }
  outbound_.clear();
  return true;
}

bool RedisWorker::claim(const std::string& stream) {
  Expected<redis::Reply, redis::RedisError> got = client_->command(
      {"SET", redis::owner_key(stream), name_, "NX", "PX", std::to_string(lease_ms_)});
  if (!got) {
    connection_lost(got.error().message);
    return false;
  }
  if (got->type != redis::Reply::Type::status) return true;  // someone else holds it
  client_->append({"GET", redis::checkpoint_key(stream)});
  client_->append({"XREVRANGE", redis::output_key(stream, "live"), "+", "-", "COUNT", "1"});
  client_->append({"XREVRANGE", redis::output_key(stream, "smoothed"), "+", "-", "COUNT", "1"});
  Expected<std::vector<redis::Reply>, redis::RedisError> replies = client_->flush();
  if (!replies) {
    connection_lost(replies.error().message);
    return false;
  }
  auto owned = std::make_unique<Owned>();
  owned->stream = stream;
  owned->worker = this;
  owned->publisher = std::make_unique<OutputPublisher>(*this, *owned);
  owned->claimed_steady_ns = steady_time_ns();
  std::optional<redis::Checkpoint> checkpoint;
  if ((*replies)[0].type == redis::Reply::Type::string) {
    const std::string& bytes = (*replies)[0].text;
    checkpoint = redis::decode_checkpoint(
        std::span(reinterpret_cast<const std::byte*>(bytes.data()), bytes.size()));
    if (!checkpoint) spdlog::warn("stream {}: unreadable checkpoint ignored", stream);
  }
  for (int k = 1; k <= 2; ++k) {
    const std::vector<redis::StreamEntry> last = redis::parse_entries((*replies)[k]);
    if (!last.empty()) {
      (k == 1 ? owned->live_written_through : owned->smoothed_written_through) = last.front().id;
    }
  }
  owned->processor = std::make_unique<StreamProcessor>(
      stream, fleet_session_id(stream), config_, *owned->publisher,
      [](std::function<std::optional<engine::SubspaceModel>()> fit) {
        return std::async(std::launch::async, std::move(fit));
      });
  if (checkpoint && !checkpoint->epoch_start_id.empty()) {
    owned->read_from = id_before(checkpoint->epoch_start_id);
    // Used when the epoch's Metadata entry was trimmed away (see process_entry).
    owned->metadata_bytes = checkpoint->metadata;
    owned->caught_up_at = checkpoint->last_input_id;
    owned->catching_up = true;
  }
  spdlog::info("stream {}: taken{}; re-processing from {} (outputs written through {} / {})",
               stream, checkpoint ? " with its checkpoint" : "", owned->read_from,
               owned->live_written_through, owned->smoothed_written_through);
  ++counters_.takeovers;
  owned_.emplace(stream, std::move(owned));
  return true;
}

void RedisWorker::write_checkpoint(Owned& owned) {
  if (owned.epoch_start_id.empty()) return;
  redis::Checkpoint checkpoint;
  checkpoint.epoch_start_id = owned.epoch_start_id;
  checkpoint.last_input_id = owned.read_from;
  checkpoint.frames_processed = owned.frames_processed;
  checkpoint.metadata = owned.metadata_bytes;
  const std::vector<std::byte> bytes = redis::encode_checkpoint(checkpoint);
  outbound_.push_back({"SET", redis::checkpoint_key(owned.stream),
                       std::string(reinterpret_cast<const char*>(bytes.data()), bytes.size())});
  owned.frames_since_checkpoint = 0;
  ++counters_.checkpoints;
}

void RedisWorker::release(const std::string& stream, bool handover) {
  auto it = owned_.find(stream);
  if (it == owned_.end()) return;
  if (client_) {
    write_checkpoint(*it->second);
    outbound_.push_back(
        {"EVAL", std::string(release_script), "1", redis::owner_key(stream), name_});
    flush_outputs();
  }
  if (handover) {
    ++counters_.handovers;
    spdlog::info("stream {}: handed over (checkpoint at {})", stream, it->second->read_from);
  }
  owned_.erase(it);
}

void RedisWorker::end_stream(Owned& owned) {
  // Everything of an ended stream goes after the release period; the outputs stay readable a
  // while longer for late consumers.
  const std::string stream = owned.stream;
  const std::string keep_ms =
      std::to_string(std::max<std::int64_t>(config_.stream_release_ms, 1) * 20);
  outbound_.push_back({"DEL", redis::input_key(stream), redis::checkpoint_key(stream)});
  outbound_.push_back({"SREM", std::string(redis::streams_key), stream});
  for (const char* kind : {"live", "smoothed", "meta", "status"}) {
    outbound_.push_back({"PEXPIRE", redis::output_key(stream, kind), keep_ms});
  }
  outbound_.push_back({"EVAL", std::string(release_script), "1", redis::owner_key(stream), name_});
  if (flush_outputs()) {
    spdlog::info("stream {}: ended and released", stream);
    owned_.erase(stream);
  }
}

bool RedisWorker::renew_leases() {
  if (owned_.empty()) return true;
  std::vector<std::string> names;
  const std::string ttl = std::to_string(lease_ms_);
  for (const auto& [stream, owned] : owned_) {
    names.push_back(stream);
    client_->append({"EVAL", renew_script, "1", redis::owner_key(stream), name_, ttl});
    client_->append({"XREVRANGE", redis::input_key(stream), "+", "-", "COUNT", "1"});
  }
  Expected<std::vector<redis::Reply>, redis::RedisError> replies = client_->flush();
  if (!replies) {
    connection_lost(replies.error().message);
    return false;
  }
  for (std::size_t i = 0; i < names.size(); ++i) {
    auto it = owned_.find(names[i]);
    const std::vector<redis::StreamEntry> newest = redis::parse_entries((*replies)[2 * i + 1]);
    if (!newest.empty()) it->second->newest_input_id = newest.front().id;
    if ((*replies)[2 * i].integer == 1) continue;
    spdlog::warn("stream {}: lease lost (another worker holds it); dropping it", names[i]);
    ++counters_.leases_lost;
    owned_.erase(it);
  }
  return true;
}

bool RedisWorker::balance() {
  // Workers alive: their status keys (they expire with a dead worker's lease period).
  std::size_t workers = 0;
  std::string cursor = "0";
  do {
    Expected<redis::Reply, redis::RedisError> scan =
        client_->command({"SCAN", cursor, "MATCH", "markerfill:status:*", "COUNT", "1000"});
    if (!scan) {
      connection_lost(scan.error().message);
      return false;
    }
    if (scan->elements.size() != 2) break;
    cursor = scan->elements[0].text;
    workers += scan->elements[1].elements.size();
  } while (cursor != "0");
  workers = std::max<std::size_t>(workers, 1);
  Expected<redis::Reply, redis::RedisError> members =
      client_->command({"SMEMBERS", redis::streams_key});
  if (!members) {
    connection_lost(members.error().message);
    return false;
  }
  std::vector<std::string> streams;
  for (const redis::Reply& member : members->elements) streams.push_back(member.text);
  fleet_streams_ = streams.size();
  fleet_workers_ = workers;
  const std::size_t quota = (streams.size() + workers - 1) / workers;
  const std::int64_t now = steady_time_ns();
  if (owned_.size() > quota && now >= next_release_ns_ && !stop_requested_.load()) {
    // Hand one over per period: a worker that joined later takes its share.
    std::string newest;
    std::int64_t newest_ns = -1;
    for (const auto& [stream, owned] : owned_) {
      if (owned->claimed_steady_ns > newest_ns) {
        newest_ns = owned->claimed_steady_ns;
        newest = stream;
      }
    }
    release(newest, true);
    next_release_ns_ = now + 2 * lease_ms_ * 1'000'000;
    return client_.has_value();
  }
  if (owned_.size() >= quota) return true;
  std::vector<std::string> free;
  for (const std::string& stream : streams) {
    if (!owned_.contains(stream)) client_->append({"EXISTS", redis::owner_key(stream)});
  }
  Expected<std::vector<redis::Reply>, redis::RedisError> exists = client_->flush();
  if (!exists) {
    connection_lost(exists.error().message);
    return false;
  }
  std::size_t k = 0;
  for (const std::string& stream : streams) {
    if (owned_.contains(stream)) continue;
    if ((*exists)[k++].integer == 0) free.push_back(stream);
  }
  std::shuffle(free.begin(), free.end(), std::mt19937(std::random_device{}()));
  for (const std::string& stream : free) {
    if (owned_.size() >= quota) break;
    if (!claim(stream)) return false;
  }
  return true;
}

bool RedisWorker::publish_status() {
  nlohmann::json streams = nlohmann::json::object();
  for (const auto& [stream, owned] : owned_) {
    const StreamCounters& c = owned->processor->counters();
    const std::uint64_t newest_ms = id_ms(owned->newest_input_id);
    const std::uint64_t done_ms = id_ms(owned->read_from);
    streams[stream] = {
        {"last_input_id", owned->read_from},
        {"lag_ms", newest_ms > done_ms ? newest_ms - done_ms : 0},
        {"catching_up", owned->catching_up},
        {"frames_in", c.frames_in},
        {"live_out", c.live_out},
        {"smoothed_out", c.smoothed_out},
        {"ended", owned->ended_steady_ns.has_value()},
    };
  }
  const nlohmann::json status = {
      {"worker", name_},
      {"pid", getpid()},
      {"redis", client_ ? "connected" : "lost"},
      {"uptime_s", static_cast<double>(steady_time_ns() - started_ns_) * 1e-9},
      {"fleet", {{"streams", fleet_streams_}, {"workers", fleet_workers_}}},
      {"streams", streams},
      {"counters",
       {{"entries_in", counters_.entries_in},
        {"outputs_written", counters_.outputs_written},
        {"duplicates_refused", counters_.duplicates_refused},
        {"output_errors", counters_.output_errors},
        {"takeovers", counters_.takeovers},
        {"handovers", counters_.handovers},
        {"leases_lost", counters_.leases_lost},
        {"checkpoints", counters_.checkpoints},
        {"redis_losses", counters_.redis_losses},
        {"reconnects", counters_.reconnects}}},
  };
  Expected<redis::Reply, redis::RedisError> set = client_->command(
      {"SET", redis::status_key(name_), status.dump(), "PX", std::to_string(2 * lease_ms_)});
  if (!set) {
    connection_lost(set.error().message);
    return false;
  }
  return true;
}

void RedisWorker::maintain() {
  if (!renew_leases() || !publish_status() || !balance()) return;
  const std::int64_t now = steady_time_ns();
  std::vector<Owned*> ended;
  for (auto& [stream, owned] : owned_) {
    if (owned->ended_steady_ns &&
        now - *owned->ended_steady_ns >= config_.stream_release_ms * 1'000'000) {
      ended.push_back(owned.get());
    }
  }
  for (Owned* owned : ended) end_stream(*owned);
}

void RedisWorker::process_entry(Owned& owned, const redis::StreamEntry& entry) {
  ++counters_.entries_in;
  owned.entry_id = entry.id;
  const std::string* bytes = entry.field(redis::message_field);
  if (bytes != nullptr) {
    const std::span<const std::byte> span(reinterpret_cast<const std::byte*>(bytes->data()),
                                          bytes->size());
    const protocol::DecodeResult<protocol::MessageHeader> header = protocol::peek_header(span);
    if (header && header->type == protocol::MessageType::frame &&
        !owned.processor->has_metadata()) {
      // No metadata yet (it was trimmed): the checkpoint's, when there is one.
      if (!owned.metadata_bytes.empty()) {
        protocol::FrameMessage unused;
        protocol::dispatch(owned.metadata_bytes, owned, unused);
      }
    }
    protocol::FrameMessage frame;
    protocol::dispatch(span, owned, frame);
  } else {
    owned.processor->on_malformed(protocol::DecodeError::too_short);
  }
  owned.read_from = entry.id;
  if (owned.catching_up && !redis::stream_id_less(owned.read_from, owned.caught_up_at)) {
    owned.catching_up = false;
    spdlog::info("stream {}: caught up at {} ({:.0f} ms after the takeover)", owned.stream,
                 owned.read_from,
                 static_cast<double>(steady_time_ns() - owned.claimed_steady_ns) * 1e-6);
  }
  if (owned.frames_since_checkpoint >= owned.checkpoint_every) write_checkpoint(owned);
}

bool RedisWorker::read_and_process() {
  if (owned_.empty()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    return true;
  }
  std::vector<std::string> args = {"XREAD", "COUNT", "64", "BLOCK", "20", "STREAMS"};
  for (const auto& [stream, owned] : owned_) args.push_back(redis::input_key(stream));
  for (const auto& [stream, owned] : owned_) args.push_back(owned->read_from);
  const std::vector<std::string_view> views(args.begin(), args.end());
  Expected<redis::Reply, redis::RedisError> reply = client_->command(views);
  if (!reply) {
    connection_lost(reply.error().message);
    return false;
  }
  if (reply->is_error()) {
    spdlog::warn("XREAD refused: {}", reply->text);
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    return true;
  }
  for (const auto& [key, entries] : redis::parse_xread(*reply)) {
    const std::string stream = key.substr(redis::input_key("").size());
    for (const redis::StreamEntry& entry : entries) {
      // A long catch-up must not let the leases lapse.
      if (steady_time_ns() >= next_renew_ns_) {
        next_renew_ns_ = steady_time_ns() + lease_ms_ * 200'000;
        if (!flush_outputs() || !renew_leases()) return false;
      }
      auto it = owned_.find(stream);
      if (it == owned_.end()) break;
      process_entry(*it->second, entry);
    }
  }
  return flush_outputs();
}

int RedisWorker::run() {
  started_ns_ = steady_time_ns();
  max_len_ = std::to_string(config_.redis_max_len);
  if (config_.handle_signals) install_stop_handlers();
  spdlog::info("worker {} of the fleet at redis://{}:{} (lease {} ms)", name_, endpoint_.host,
               endpoint_.port, lease_ms_);
  const std::int64_t maintain_period_ns = std::max<std::int64_t>(lease_ms_ / 5, 10) * 1'000'000;
  while (!stop_requested_.load() && !signal_stop.load()) {
    if (!client_) {
      if (!reconnect()) std::this_thread::sleep_for(std::chrono::milliseconds(20));
      continue;
    }
    const std::int64_t now = steady_time_ns();
    if (now >= next_maintain_ns_) {
      next_maintain_ns_ = now + maintain_period_ns;
      next_renew_ns_ = next_maintain_ns_;
      maintain();
      if (!client_) continue;
    }
    read_and_process();
  }
  spdlog::info("stopping: checkpointing and handing over {} streams", owned_.size());
  if (client_) {
    std::vector<std::string> names;
    for (const auto& [stream, owned] : owned_) names.push_back(stream);
    for (const std::string& stream : names) release(stream, true);
    if (client_) (void)client_->command({"DEL", redis::status_key(name_)});
  }
  return 0;
}

int redis_worker_main(const Config& config) {
  Expected<redis::RedisEndpoint, Error> endpoint = redis::parse_redis_url(config.redis_url);
  if (!endpoint) {
    std::fprintf(stderr, "markerfilld: %s\n", endpoint.error().message.c_str());
    return 2;
  }
  RedisWorker worker(config, *endpoint);
  if (const Expected<void, Error> connected = worker.connect(); !connected) {
    std::fprintf(stderr, "markerfilld: %s\n", connected.error().message.c_str());
    return 1;
  }
  return worker.run();
}

}  // namespace markerfill::server
