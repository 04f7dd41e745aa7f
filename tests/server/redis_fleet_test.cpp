// markerfilld --redis: real redis-server and markerfilld processes (skipped without
// redis-server): failover by SIGKILL, balance and SIGTERM handover, Redis restarts, and the
// equivalence of the fleet's output with the streaming fill.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <thread>

#include "child_process.hpp"
#include "markerfill/protocol/codec.hpp"
#include "markerfill/redis/fleet.hpp"
#include "markerfill/redis/redis_client.hpp"
#include "test_support.hpp"

namespace markerfill::server::test {
namespace {

using namespace std::chrono_literals;
using SteadyClock = std::chrono::steady_clock;
namespace fs = std::filesystem;
using markerfill::test::ChildProcess;
using markerfill::test::free_tcp_port;
using markerfill::test::read_file;
using markerfill::test::SpawnOptions;

const std::string tennis = "ktk_derrick_tennis-serve.c3d";  // complete: the truth of the gaps

std::string find_redis_server() {
  for (const char* dir : {"/usr/bin", "/usr/local/bin", "/usr/sbin"}) {
    const std::string path = std::string(dir) + "/redis-server";
    if (access(path.c_str(), X_OK) == 0) return path;
  }
  return {};
}

// A child process with stdout and stderr appended to `log`; killed on destruction if running.
ChildProcess start(const std::vector<std::string>& args, const fs::path& log) {
  return ChildProcess(args, SpawnOptions::to_file(log.string(), true));
}

std::optional<redis::RedisClient> connect_to(int port, std::chrono::milliseconds timeout) {
  const auto deadline = SteadyClock::now() + timeout;
  while (SteadyClock::now() < deadline) {
    Expected<redis::RedisClient, redis::RedisError> client =
        redis::RedisClient::connect({"127.0.0.1", port}, 500, 5000);
    if (client) {
      Expected<redis::Reply, redis::RedisError> pong = client->command({"PING"});
      if (pong && !pong->is_error()) return std::move(client).value();
    }
    std::this_thread::sleep_for(20ms);
  }
  return std::nullopt;
}

// One test's Redis, workers and scratch directory.
class Fleet {
 public:
  explicit Fleet(const std::string& name)
      : dir_(fs::temp_directory_path() / ("mf-fleet-" + name + "-" + std::to_string(getpid()))) {
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    port_ = free_tcp_port();
  }
  ~Fleet() {
    workers_.clear();
    redis_ = ChildProcess();
    fs::remove_all(dir_);
  }
  // durable: an append-only file in the scratch directory, so a restart keeps the streams.
  bool start_redis(bool durable = false) {
    std::vector<std::string> args = {find_redis_server(),
                                     "--port",
                                     std::to_string(port_),
                                     "--bind",
                                     "127.0.0.1",
                                     "--save",
                                     "",
                                     "--dir",
                                     dir_.string()};
    if (durable) {
      args.insert(args.end(), {"--appendonly", "yes", "--appendfsync", "always"});
    } else {
      args.insert(args.end(), {"--appendonly", "no"});
    }
    redis_ = start(args, dir_ / "redis.log");
    std::optional<redis::RedisClient> client = connect_to(port_, 10s);
    return client.has_value();
  }
  void stop_redis() {
    redis_.signal(SIGTERM);
    redis_.wait(10s);
  }
  ChildProcess& start_worker(const std::string& name) {
    workers_[name] = start({MARKERFILLD_PATH, "--redis", url(), "--worker-name", name,
                            "--log-level", "info", "--stream-release-ms", "600000",
                            // The recording is sent 4.8x faster than captured: no jump test.
                            "--max-marker-speed-m-s", "0"},
                           log_of(name));
    return workers_[name];
  }
  ChildProcess& worker(const std::string& name) { return workers_.at(name); }
  [[nodiscard]] fs::path log_of(const std::string& name) const { return dir_ / (name + ".log"); }
  [[nodiscard]] std::string url() const { return "redis://127.0.0.1:" + std::to_string(port_); }
  [[nodiscard]] int port() const { return port_; }
  [[nodiscard]] const fs::path& dir() const { return dir_; }
  std::string logs() const {
    std::string all;
    for (const auto& [name, process] : workers_)
      all += "--- " + name + "\n" + read_file(log_of(name));
    return all;
  }

 private:
  fs::path dir_;
  int port_ = 0;
  ChildProcess redis_;
  std::map<std::string, ChildProcess> workers_;
};

// The recording with gaps as the producer sends it, and the truth of the gaps.
struct GappedRecording {
  Recording input;
  engine::FrameMatrix truth_mm;
  std::vector<std::pair<std::ptrdiff_t, std::ptrdiff_t>> gaps;  // (frame, marker) hidden
};

GappedRecording gapped(std::ptrdiff_t frames, double rate_hz) {
  GappedRecording out;
  std::optional<Recording> recording = load_recording(tennis, frames);
  if (!recording) return out;
  out.input = *recording;
  out.input.rate_hz = rate_hz;
  out.truth_mm = recording->frames_mm;
  const std::ptrdiff_t markers = out.input.frames_mm.cols() / 3;
  // Gaps of 0.25 s on a few markers, after the warm-up so the subspace model fills them.
  const std::ptrdiff_t length = static_cast<std::ptrdiff_t>(rate_hz / 4);
  for (std::ptrdiff_t g = 0; g < 8; ++g) {
    const std::ptrdiff_t start = 2 * static_cast<std::ptrdiff_t>(rate_hz) + 37 + g * (frames / 10);
    const std::ptrdiff_t marker = (5 + 7 * g) % markers;
    for (std::ptrdiff_t t = start; t < std::min(frames, start + length); ++t) {
      out.input.frames_mm.block(t, 3 * marker, 1, 3).setConstant(std::nan(""));
      out.gaps.emplace_back(t, marker);
    }
  }
  return out;
}

std::string as_text(const std::vector<std::byte>& bytes) {
  return {reinterpret_cast<const char*>(bytes.data()), bytes.size()};
}

// Appends Metadata, frames and EndOfStream to markerfill:in:<stream> at `rate_hz` with
// explicit IDs (so a resend after a lost connection is refused, not doubled), reconnecting
// while Redis is away. Returns the input IDs of the frames.
std::vector<std::string> produce(int port, const std::string& stream, const Recording& recording,
                                 double pace_hz, std::atomic<std::ptrdiff_t>* progress = nullptr) {
  std::vector<std::string> ids;
  std::optional<redis::RedisClient> client = connect_to(port, 10s);
  if (!client) return ids;
  const std::uint64_t base_ms = static_cast<std::uint64_t>(wall_time_ns() / 1'000'000);
  const std::string key = redis::input_key(stream);
  auto append = [&](const std::vector<std::byte>& bytes, std::uint64_t k) {
    const std::string id = std::to_string(base_ms) + "-" + std::to_string(k);
    while (true) {
      if (client) {
        client->append({"SADD", redis::streams_key, stream});
        client->append({"XADD", key, id, redis::message_field, as_text(bytes)});
        Expected<std::vector<redis::Reply>, redis::RedisError> replies = client->flush();
        if (replies) break;
        client.reset();
      }
      client = connect_to(port, 100ms);
    }
    return id;
  };
  protocol::MetadataMessage metadata;
  metadata.stream = stream;
  metadata.metadata_version = 1;
  metadata.marker_names = recording.names;
  metadata.rate_hz = recording.rate_hz;
  std::vector<std::byte> bytes;
  EXPECT_TRUE(protocol::encode(metadata, bytes).ok());
  append(bytes, 0);
  const auto start = SteadyClock::now();
  const std::ptrdiff_t T = recording.frames_mm.rows();
  for (std::ptrdiff_t t = 0; t < T; ++t) {
    std::this_thread::sleep_until(start + std::chrono::nanoseconds(static_cast<std::int64_t>(
                                              static_cast<double>(t) * 1e9 / pace_hz)));
    protocol::FrameMessage frame = input_frame(stream, recording, t, static_cast<std::uint64_t>(t));
    frame.capture_time_ns = wall_time_ns();
    EXPECT_TRUE(protocol::encode(frame, bytes).ok());
    ids.push_back(append(bytes, static_cast<std::uint64_t>(t + 1)));
    if (progress != nullptr) progress->store(t + 1);
  }
  protocol::EndOfStreamMessage end;
  end.stream = stream;
  end.frame_count = static_cast<std::uint64_t>(T);
  end.last_source_frame = recording.first_frame + T - 1;
  EXPECT_TRUE(protocol::encode(end, bytes).ok());
  append(bytes, static_cast<std::uint64_t>(T + 1));
  return ids;
}

struct Output {
  std::vector<std::string> frame_ids;
  std::vector<protocol::FrameMessage> frames;
  bool ended = false;
};

Output read_output(redis::RedisClient& client, const std::string& stream, const char* topic) {
  Output out;
  Expected<redis::Reply, redis::RedisError> reply =
      client.command({"XRANGE", redis::output_key(stream, topic), "-", "+"});
  if (!reply) return out;
  for (const redis::StreamEntry& entry : redis::parse_entries(*reply)) {
    const std::string* bytes = entry.field(redis::message_field);
    if (bytes == nullptr) continue;
    const std::span span(reinterpret_cast<const std::byte*>(bytes->data()), bytes->size());
    protocol::DecodeResult<protocol::Message> message = protocol::decode(span);
    if (!message) continue;
    if (auto* frame = std::get_if<protocol::FrameMessage>(&*message)) {
      out.frame_ids.push_back(entry.id);
      out.frames.push_back(std::move(*frame));
    } else if (std::holds_alternative<protocol::EndOfStreamMessage>(*message)) {
      out.ended = true;
    }
  }
  return out;
}

// Waits until both outputs of every stream carry their EndOfStream.
bool wait_for_end(int port, const std::vector<std::string>& streams, std::chrono::seconds timeout) {
  std::optional<redis::RedisClient> client = connect_to(port, 10s);
  const auto deadline = SteadyClock::now() + timeout;
  while (client && SteadyClock::now() < deadline) {
    bool all = true;
    for (const std::string& stream : streams) {
      for (const char* topic : {"live", "smoothed"}) {
        Expected<redis::Reply, redis::RedisError> last = client->command(
            {"XREVRANGE", redis::output_key(stream, topic), "+", "-", "COUNT", "1"});
        if (!last) return false;
        const std::vector<redis::StreamEntry> entries = redis::parse_entries(*last);
        bool ended = false;
        if (!entries.empty()) {
          if (const std::string* bytes = entries.front().field(redis::message_field)) {
            const std::span span(reinterpret_cast<const std::byte*>(bytes->data()), bytes->size());
            const auto header = protocol::peek_header(span);
            ended = header && header->type == protocol::MessageType::end_of_stream;
          }
        }
        all = all && ended;
      }
    }
    if (all) return true;
    std::this_thread::sleep_for(50ms);
  }
  return false;
}

// The fleet's settings for a stream of this rate, as StreamingFiller options.
engine::StreamingOptions fleet_options(double rate_hz) {
  Config config;
  config.never_block = false;
  return stream_options(config, rate_hz);
}

// Every input frame exactly once, in order, under its input ID, and bit for bit the streaming
// fill of the same frames.
void expect_complete_and_exact(redis::RedisClient& client, const std::string& stream,
                               const std::vector<std::string>& input_ids,
                               const ReferenceRun& reference) {
  for (const char* topic : {"live", "smoothed"}) {
    SCOPED_TRACE(stream + "/" + topic);
    const Output out = read_output(client, stream, topic);
    EXPECT_TRUE(out.ended);
    EXPECT_EQ(out.frame_ids, input_ids);
    const bool smoothed = std::string(topic) == "smoothed";
    expect_frames_match(out.frames, smoothed ? reference.smoothed : reference.live, smoothed, 0.0);
  }
}

// RMS error of the smoothed output over the hidden samples.
double gap_rms_mm(const std::vector<protocol::FrameMessage>& frames, const GappedRecording& g) {
  double sum = 0.0;
  std::size_t n = 0;
  for (const auto& [t, k] : g.gaps) {
    if (static_cast<std::size_t>(t) >= frames.size()) continue;
    for (std::ptrdiff_t c = 0; c < 3; ++c) {
      const double e =
          frames[static_cast<std::size_t>(t)].positions_mm[static_cast<std::size_t>(3 * k + c)] -
          g.truth_mm(t, 3 * k + c);
      if (std::isfinite(e)) {
        sum += e * e;
        ++n;
      }
    }
  }
  return n > 0 ? std::sqrt(sum / static_cast<double>(n)) : std::nan("");
}

double gap_rms_mm(const std::vector<engine::StreamFrame>& frames, const GappedRecording& g) {
  std::vector<protocol::FrameMessage> as_messages(frames.size());
  for (std::size_t t = 0; t < frames.size(); ++t) {
    as_messages[t].positions_mm.assign(frames[t].positions.data(),
                                       frames[t].positions.data() + frames[t].positions.size());
  }
  return gap_rms_mm(as_messages, g);
}

std::map<std::string, std::string> owners(redis::RedisClient& client,
                                          const std::vector<std::string>& streams) {
  std::map<std::string, std::string> out;
  for (const std::string& stream : streams) {
    Expected<redis::Reply, redis::RedisError> owner =
        client.command({"GET", redis::owner_key(stream)});
    if (owner && owner->type == redis::Reply::Type::string) out[stream] = owner->text;
  }
  return out;
}

#define SKIP_WITHOUT_REDIS()                                                        \
  if (find_redis_server().empty()) {                                                \
    GTEST_SKIP() << "redis-server is not installed (apt-get install redis-server)"; \
  }

TEST(FleetCheckpoint, RoundTripsAndRefusesDamagedBytes) {
  redis::Checkpoint checkpoint;
  checkpoint.epoch_start_id = "1700000000000-0";
  checkpoint.last_input_id = "1700000004000-17";
  checkpoint.frames_processed = 961;
  checkpoint.metadata = {std::byte{1}, std::byte{2}, std::byte{3}};
  const std::vector<std::byte> bytes = redis::encode_checkpoint(checkpoint);
  const std::optional<redis::Checkpoint> back = redis::decode_checkpoint(bytes);
  ASSERT_TRUE(back);
  EXPECT_EQ(back->epoch_start_id, checkpoint.epoch_start_id);
  EXPECT_EQ(back->last_input_id, checkpoint.last_input_id);
  EXPECT_EQ(back->frames_processed, 961U);
  EXPECT_EQ(back->metadata, checkpoint.metadata);
  for (std::size_t n = 0; n < bytes.size(); ++n) {
    EXPECT_FALSE(redis::decode_checkpoint(std::span(bytes).first(n))) << n << " bytes";
  }
  std::vector<std::byte> other_version = bytes;
  other_version[4] = std::byte{2};
  EXPECT_FALSE(redis::decode_checkpoint(other_version));
}

TEST(RedisUrl, ParsesHostAndPortAndRefusesTheRest) {
  const auto ok = redis::parse_redis_url("redis://10.0.0.5:7000");
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->host, "10.0.0.5");
  EXPECT_EQ(ok->port, 7000);
  EXPECT_EQ(redis::parse_redis_url("redis://cache")->port, 6379);
  EXPECT_FALSE(redis::parse_redis_url("tcp://127.0.0.1:5555"));
  EXPECT_FALSE(redis::parse_redis_url("redis://host:0"));
  EXPECT_FALSE(redis::parse_redis_url("redis://host:99999"));
  EXPECT_FALSE(redis::parse_redis_url("redis://:6379"));
  EXPECT_TRUE(redis::stream_id_less("9-5", "10-0"));
  EXPECT_FALSE(redis::stream_id_less("10-0", "10-0"));
}

TEST(RedisFleet, UnreachableRedisAtStartExitsOneWithOneLine) {
  const fs::path log = fs::temp_directory_path() / ("mf-unreachable-" + std::to_string(getpid()));
  fs::remove(log);
  ChildProcess worker = start(
      {MARKERFILLD_PATH, "--redis", "redis://127.0.0.1:" + std::to_string(free_tcp_port())}, log);
  EXPECT_EQ(worker.wait(10s), 1);
  const std::string text = read_file(log.string());
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 1) << text;
  EXPECT_NE(text.find("cannot reach Redis"), std::string::npos) << text;
  fs::remove(log);
}

TEST(RedisFleet, BadFleetSettingsExitTwoWithOneLine) {
  const fs::path log = fs::temp_directory_path() / ("mf-badfleet-" + std::to_string(getpid()));
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"--redis", "http://127.0.0.1:6379"},
        std::vector<std::string>{"--redis", "redis://127.0.0.1:70000"},
        std::vector<std::string>{"--redis", "redis://127.0.0.1:6379", "--lease-ms", "10"}}) {
    fs::remove(log);
    std::vector<std::string> command = {MARKERFILLD_PATH};
    command.insert(command.end(), args.begin(), args.end());
    ChildProcess worker = start(command, log);
    EXPECT_EQ(worker.wait(10s), 2) << args[1];
    const std::string text = read_file(log.string());
    EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 1) << text;
  }
  fs::remove(log);
}

TEST(RedisFleet, ReplayThroughOneWorkerEqualsTheStreamingFillBitForBit) {
  SKIP_WITHOUT_REDIS();
  Fleet fleet("equal");
  ASSERT_TRUE(fleet.start_redis());
  fleet.start_worker("w1");
  const std::string file =
      std::string(MARKERFILL_TEST_DATA_DIR) + "/ktk_derrick_tennis-serve-nan.c3d";
  ChildProcess replay = start({MARKERFILL_CLI_PATH, "replay", file, "--to", fleet.url(), "--stream",
                               "serve", "--rate", "max", "-q"},
                              fleet.dir() / "replay.log");
  ASSERT_EQ(replay.wait(60s), 0) << read_file(fleet.dir() / "replay.log");
  ASSERT_TRUE(wait_for_end(fleet.port(), {"serve"}, 120s)) << fleet.logs();

  std::optional<redis::RedisClient> client = connect_to(fleet.port(), 5s);
  ASSERT_TRUE(client);
  Expected<redis::Reply, redis::RedisError> input =
      client->command({"XRANGE", redis::input_key("serve"), "-", "+"});
  ASSERT_TRUE(input);
  std::vector<std::string> frame_ids;
  for (const redis::StreamEntry& entry : redis::parse_entries(*input)) {
    const std::string* bytes = entry.field(redis::message_field);
    ASSERT_NE(bytes, nullptr);
    const auto header = protocol::peek_header(
        std::span(reinterpret_cast<const std::byte*>(bytes->data()), bytes->size()));
    ASSERT_TRUE(header);
    if (header->type == protocol::MessageType::frame) frame_ids.push_back(entry.id);
  }
  const std::optional<Recording> recording = load_recording("ktk_derrick_tennis-serve-nan.c3d");
  ASSERT_TRUE(recording);
  ASSERT_EQ(frame_ids.size(), static_cast<std::size_t>(recording->frames_mm.rows()));
  const ReferenceRun reference =
      run_reference(recording->frames_mm, fleet_options(recording->rate_hz));
  ASSERT_GE(reference.live.back().model_version, 2U) << "a refit swap expected";
  expect_complete_and_exact(*client, "serve", frame_ids, reference);

  // And `markerfill record --from redis://` reads the same stream to a file.
  const fs::path out = fleet.dir() / "serve.trc";
  ChildProcess record =
      start({MARKERFILL_CLI_PATH, "record", "--from", fleet.url(), "--stream", "serve", "--topic",
             "smoothed", "--out", out.string(), "--timeout-ms", "20000"},
            fleet.dir() / "record.log");
  EXPECT_EQ(record.wait(60s), 0) << read_file(fleet.dir() / "record.log");
  EXPECT_NE(read_file(fleet.dir() / "record.log").find("1092 frames"), std::string::npos)
      << read_file(fleet.dir() / "record.log");

  // `markerfill status --redis` lists the worker and the stream it owns.
  ChildProcess status =
      start({MARKERFILL_CLI_PATH, "status", "--redis", fleet.url()}, fleet.dir() / "status.log");
  EXPECT_EQ(status.wait(30s), 0);
  const std::string listed = read_file(fleet.dir() / "status.log");
  EXPECT_NE(listed.find("1 workers"), std::string::npos) << listed;
  EXPECT_NE(listed.find("worker w1  redis connected  streams 1"), std::string::npos) << listed;
  EXPECT_NE(listed.find("stream serve"), std::string::npos) << listed;
}

TEST(RedisFleet, SigkillOfTheOwnerMidStreamLosesNoFrameAndKeepsTheFill) {
  SKIP_WITHOUT_REDIS();
  Fleet fleet("sigkill");
  ASSERT_TRUE(fleet.start_redis());
  for (const char* name : {"w1", "w2", "w3"}) fleet.start_worker(name);
  const double rate_hz = 240.0;
  const GappedRecording g = gapped(1092, rate_hz);
  ASSERT_GT(g.gaps.size(), 0U);
  std::atomic<std::ptrdiff_t> progress{0};
  std::vector<std::string> ids;
  std::jthread producer(
      [&] { ids = produce(fleet.port(), "capture", g.input, rate_hz, &progress); });

  // Mid-stream (after the warm-up and a few refits), kill whoever owns it.
  while (progress.load() < 700) std::this_thread::sleep_for(5ms);
  std::optional<redis::RedisClient> client = connect_to(fleet.port(), 5s);
  ASSERT_TRUE(client);
  const std::map<std::string, std::string> owner = owners(*client, {"capture"});
  ASSERT_EQ(owner.count("capture"), 1U) << fleet.logs();
  const std::string victim = owner.at("capture");
  fleet.worker(victim).signal(SIGKILL);
  EXPECT_EQ(fleet.worker(victim).wait(5s), 128 + SIGKILL);
  producer.join();
  ASSERT_TRUE(wait_for_end(fleet.port(), {"capture"}, 120s)) << fleet.logs();

  const ReferenceRun reference = run_reference(g.input.frames_mm, fleet_options(rate_hz));
  expect_complete_and_exact(*client, "capture", ids, reference);
  EXPECT_NE(owners(*client, {"capture"})["capture"], victim);

  // Interruption: the longest time without new live output.
  const Output live = read_output(*client, "capture", "live");
  std::int64_t longest_ns = 0;
  for (std::size_t i = 1; i < live.frames.size(); ++i) {
    longest_ns =
        std::max(longest_ns, live.frames[i].publish_time_ns - live.frames[i - 1].publish_time_ns);
  }
  const Output smoothed = read_output(*client, "capture", "smoothed");
  const double error = gap_rms_mm(smoothed.frames, g);
  const double uninterrupted = gap_rms_mm(reference.smoothed, g);
  std::printf(
      "fleet SIGKILL failover: longest output pause %.0f ms; gap RMS %.3f mm vs %.3f mm "
      "uninterrupted (x%.3f)\n",
      static_cast<double>(longest_ns) * 1e-6, error, uninterrupted, error / uninterrupted);
#if defined(MARKERFILL_SANITIZED)
  // Re-processing runs several times slower under a sanitizer: only the exactness is checked.
  EXPECT_LE(longest_ns, 20'000'000'000) << fleet.logs();
#else
  EXPECT_LE(longest_ns, 1'000'000'000) << fleet.logs();
#endif
  EXPECT_LE(error, 1.05 * uninterrupted);
}

TEST(RedisFleet, TenStreamsBalanceOverThreeWorkersAndSigtermHandsOver) {
  SKIP_WITHOUT_REDIS();
#if defined(MARKERFILL_SANITIZED)
  // Ten real-time streams whose fits the workers wait for: at sanitizer speed they cannot keep
  // up (the fits alone take minutes) and the leases lapse. The same lease, checkpoint and
  // takeover code runs under the sanitizer in the one-stream tests above and below.
  GTEST_SKIP() << "a real-time load test, not run in sanitizer builds";
#endif
  Fleet fleet("balance");
  ASSERT_TRUE(fleet.start_redis());
  fleet.start_worker("w1");
  fleet.start_worker("w2");
  // 100 Hz: the 1 092 frames last 11 s, time for the balancing below before the handover even
  // on a loaded machine.
  const double rate_hz = 100.0;
  std::optional<Recording> recording = load_recording(tennis, 1092);
  ASSERT_TRUE(recording);
  recording->rate_hz = rate_hz;
  std::vector<std::string> streams;
  for (int s = 0; s < 10; ++s) streams.push_back("stage" + std::to_string(s));
  std::vector<std::vector<std::string>> ids(streams.size());
  std::atomic<std::ptrdiff_t> progress{0};
  // jthread: a failed assertion below returns with the producers joined, not terminated.
  std::vector<std::jthread> producers;
  for (std::size_t s = 0; s < streams.size(); ++s) {
    producers.emplace_back([&, s] {
      ids[s] = produce(fleet.port(), streams[s], *recording, rate_hz, s == 0 ? &progress : nullptr);
    });
  }
  std::optional<redis::RedisClient> client = connect_to(fleet.port(), 5s);
  ASSERT_TRUE(client);
  auto counts = [&] {
    std::map<std::string, int> by_worker;
    for (const auto& [stream, worker] : owners(*client, streams)) ++by_worker[worker];
    return by_worker;
  };
  // Two workers share the ten streams: at most ceil(10/2) + 1 each.
  auto deadline = SteadyClock::now() + 20s;
  while (owners(*client, streams).size() < streams.size() && SteadyClock::now() < deadline) {
    std::this_thread::sleep_for(20ms);
  }
  ASSERT_EQ(owners(*client, streams).size(), streams.size()) << fleet.logs();
  // A third worker joins and takes its share; then no one holds more than ceil(10/3) + 1.
  fleet.start_worker("w3");
  // Claims race at start and streams are handed over one at a time: the rule holds once the
  // fleet has settled, which it must within the deadline.
  auto settled = [&] {
    std::map<std::string, int> c = counts();
    if (c["w3"] < 2) return false;
    for (const auto& [worker, count] : c) {
      if (count > 5) return false;
    }
    return true;
  };
  deadline = SteadyClock::now() + 20s;
  while (!settled() && SteadyClock::now() < deadline) std::this_thread::sleep_for(20ms);
  std::map<std::string, int> by_worker = counts();
  EXPECT_GE(by_worker["w3"], 2) << fleet.logs();
  for (const auto& [worker, count] : by_worker) EXPECT_LE(count, 5) << worker;

  // SIGTERM one: it checkpoints and hands its streams over; no frame is lost.
  ASSERT_LT(progress.load(), 1000) << "the streams ended before the handover";
  fleet.worker("w1").signal(SIGTERM);
  EXPECT_EQ(fleet.worker("w1").wait(10s), 0);
  EXPECT_NE(read_file(fleet.log_of("w1")).find("handed over"), std::string::npos);
  for (std::jthread& producer : producers) producer.join();
  ASSERT_TRUE(wait_for_end(fleet.port(), streams, 180s)) << fleet.logs();
  by_worker = counts();
  EXPECT_EQ(by_worker.count("w1"), 0U);
  const ReferenceRun reference = run_reference(recording->frames_mm, fleet_options(rate_hz));
  for (std::size_t s = 0; s < streams.size(); ++s) {
    expect_complete_and_exact(*client, streams[s], ids[s], reference);
  }
}

TEST(RedisFleet, RedisRestartMidRunIsRetriedWithBackoffAndLosesNothing) {
  SKIP_WITHOUT_REDIS();
  Fleet fleet("restart");
  ASSERT_TRUE(fleet.start_redis(true));
  fleet.start_worker("w1");
  const double rate_hz = 240.0;
  const GappedRecording g = gapped(1092, rate_hz);
  std::atomic<std::ptrdiff_t> progress{0};
  std::vector<std::string> ids;
  std::jthread producer([&] { ids = produce(fleet.port(), "cam", g.input, rate_hz, &progress); });
  while (progress.load() < 500) std::this_thread::sleep_for(5ms);
  fleet.stop_redis();
  std::this_thread::sleep_for(1500ms);
  ASSERT_TRUE(fleet.start_redis(true));
  producer.join();
  ASSERT_TRUE(wait_for_end(fleet.port(), {"cam"}, 120s)) << fleet.logs();
  std::optional<redis::RedisClient> client = connect_to(fleet.port(), 5s);
  ASSERT_TRUE(client);
  const ReferenceRun reference = run_reference(g.input.frames_mm, fleet_options(rate_hz));
  expect_complete_and_exact(*client, "cam", ids, reference);
  const std::string log = read_file(fleet.log_of("w1"));
  EXPECT_NE(log.find("Redis lost"), std::string::npos) << log;
  EXPECT_NE(log.find("Redis back"), std::string::npos) << log;
  Expected<redis::Reply, redis::RedisError> status =
      client->command({"GET", redis::status_key("w1")});
  ASSERT_TRUE(status);
  const nlohmann::json parsed = nlohmann::json::parse(status->text);
  EXPECT_GE(parsed["counters"]["redis_losses"].get<int>(), 1);
  EXPECT_GE(parsed["counters"]["reconnects"].get<int>(), 1);
}

}  // namespace
}  // namespace markerfill::server::test
