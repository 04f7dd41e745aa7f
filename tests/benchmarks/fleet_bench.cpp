// markerfilld over Redis Streams (one --redis worker) beside markerfilld over ZeroMQ (one
// daemon), same run: N streams at 240 Hz × 50 markers, default settings, real processes.
// Prints frames/s of live output and append → output-visible latency (wall clocks, one host).
// Usage: markerfill_bench_fleet [--seconds S] [--streams 1,10,50]
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>
#include <zmq.hpp>

#include "bench_data.hpp"
#include "child_process.hpp"
#include "markerfill/protocol/codec.hpp"
#include "markerfill/protocol/frame.hpp"
#include "markerfill/protocol/latency_histogram.hpp"
#include "markerfill/protocol/topic.hpp"
#include "markerfill/redis/fleet.hpp"
#include "markerfill/redis/redis_client.hpp"

namespace {

using namespace markerfill;
using Clock = std::chrono::steady_clock;
constexpr double rate_hz = 240.0;

std::int64_t wall_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// A program (on PATH unless it has a '/') with its output to /dev/null.
markerfill::test::ChildProcess spawn(const std::vector<std::string>& args) {
  markerfill::test::SpawnOptions quiet;
  quiet.out = quiet.err = markerfill::test::ChildOutput::null;
  return markerfill::test::ChildProcess(args, quiet);
}

void stop(markerfill::test::ChildProcess& child) {
  child.signal(SIGTERM);
  child.wait_or_kill(std::chrono::seconds(30));
}

struct Result {
  std::uint64_t expected = 0;
  std::uint64_t received = 0;
  double seconds = 0.0;
  protocol::LatencyHistogram latency;
};

std::vector<std::byte> metadata_bytes(const std::string& stream, std::size_t markers) {
  protocol::MetadataMessage metadata;
  metadata.stream = stream;
  metadata.metadata_version = 1;
  for (std::size_t k = 0; k < markers; ++k) {
    std::string name = std::to_string(k);
    name.insert(name.begin(), 'm');
    metadata.marker_names.push_back(std::move(name));
  }
  metadata.rate_hz = rate_hz;
  std::vector<std::byte> bytes;
  (void)protocol::encode(metadata, bytes);
  return bytes;
}

// Frame t of stream s (each stream starts at another row), stamped now.
void frame_bytes(const std::string& stream, const engine::FrameMatrix& data, std::size_t s,
                 std::int64_t t, std::vector<std::byte>& out) {
  protocol::FrameMessage frame;
  frame.stream = stream;
  frame.sequence = static_cast<std::uint64_t>(t);
  frame.source_frame = t;
  frame.metadata_version = 1;
  const std::int64_t row = (t + static_cast<std::int64_t>(s) * 97) % data.rows();
  frame.positions_mm.assign(data.row(row).data(), data.row(row).data() + data.cols());
  frame.states.assign(static_cast<std::size_t>(data.cols() / 3), protocol::MarkerState::unset);
  frame.capture_time_ns = wall_ns();
  (void)protocol::encode(frame, out);
}

std::vector<std::byte> end_bytes(const std::string& stream, std::int64_t frames) {
  protocol::EndOfStreamMessage end;
  end.stream = stream;
  end.frame_count = static_cast<std::uint64_t>(frames);
  end.last_source_frame = frames - 1;
  std::vector<std::byte> bytes;
  (void)protocol::encode(end, bytes);
  return bytes;
}

std::string_view text(const std::vector<std::byte>& b) {
  return {reinterpret_cast<const char*>(b.data()), b.size()};
}

// One live output frame seen: latency from its capture (= append) time.
void count_frame(std::span<const std::byte> bytes, Result& result, int& ends) {
  const auto header = protocol::peek_header(bytes);
  if (!header) return;
  if (header->type == protocol::MessageType::end_of_stream) {
    ++ends;
    return;
  }
  if (header->type != protocol::MessageType::frame) return;
  protocol::FrameMessage frame;
  if (!protocol::decode_frame_into(bytes, frame).ok() || frame.smoothed) return;
  ++result.received;
  result.latency.record(wall_ns() - frame.capture_time_ns);
}

Result run_redis(const std::string& markerfilld, std::size_t streams,
                 const engine::FrameMatrix& data, std::int64_t frames) {
  Result result;
  result.expected = streams * static_cast<std::uint64_t>(frames);
  const int port = markerfill::test::free_tcp_port();
  markerfill::test::ChildProcess server =
      spawn({"redis-server", "--port", std::to_string(port), "--save", "", "--appendonly", "no"});
  const redis::RedisEndpoint endpoint{"127.0.0.1", port};
  std::optional<redis::RedisClient> probe;
  for (int i = 0; i < 200 && !probe; ++i) {
    auto c = redis::RedisClient::connect(endpoint, 200, 2000);
    if (c)
      probe.emplace(std::move(c).value());
    else
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  markerfill::test::ChildProcess worker =
      spawn({markerfilld, "--redis", "redis://127.0.0.1:" + std::to_string(port), "--worker-name",
             "bench"});
  for (int i = 0; i < 200; ++i) {
    auto r = probe->command({"EXISTS", redis::status_key("bench")});
    if (r && r->integer == 1) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  std::vector<std::string> names;
  for (std::size_t s = 0; s < streams; ++s) names.push_back("bench" + std::to_string(s));
  const auto start = Clock::now();
  std::vector<std::thread> producers;
  for (std::size_t s = 0; s < streams; ++s) {
    producers.emplace_back([&, s] {
      auto client = redis::RedisClient::connect(endpoint, 1000, 5000);
      if (!client) return;
      const std::string key = redis::input_key(names[s]);
      std::vector<std::byte> bytes =
          metadata_bytes(names[s], static_cast<std::size_t>(data.cols() / 3));
      (void)client->command({"SADD", redis::streams_key, names[s]});
      (void)client->command({"XADD", key, "*", redis::message_field, text(bytes)});
      for (std::int64_t t = 0; t < frames; ++t) {
        std::this_thread::sleep_until(
            start + std::chrono::nanoseconds(static_cast<std::int64_t>(t * 1e9 / rate_hz)));
        frame_bytes(names[s], data, s, t, bytes);
        (void)client->command({"XADD", key, "*", redis::message_field, text(bytes)});
      }
      bytes = end_bytes(names[s], frames);
      (void)client->command({"XADD", key, "*", redis::message_field, text(bytes)});
    });
  }
  auto consumer = redis::RedisClient::connect(endpoint, 1000, 5000);
  std::vector<std::string> ids(streams, "0-0");
  int ends = 0;
  const auto deadline = start + std::chrono::seconds(frames / 240 + 120);
  while (consumer && ends < static_cast<int>(streams) && Clock::now() < deadline) {
    std::vector<std::string> args = {"XREAD", "COUNT", "1000", "BLOCK", "100", "STREAMS"};
    for (const std::string& n : names) args.push_back(redis::output_key(n, "live"));
    for (const std::string& id : ids) args.push_back(id);
    const std::vector<std::string_view> views(args.begin(), args.end());
    auto reply = consumer->command(views);
    if (!reply) break;
    for (const auto& [key, entries] : redis::parse_xread(*reply)) {
      std::size_t s = 0;
      while (s < streams && redis::output_key(names[s], "live") != key) ++s;
      for (const redis::StreamEntry& entry : entries) {
        if (s < streams) ids[s] = entry.id;
        const std::string* bytes = entry.field(redis::message_field);
        if (bytes == nullptr) continue;
        count_frame(std::span(reinterpret_cast<const std::byte*>(bytes->data()), bytes->size()),
                    result, ends);
      }
    }
  }
  result.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  for (std::thread& p : producers) p.join();
  stop(worker);
  stop(server);
  return result;
}

Result run_zmq(const std::string& markerfilld, std::size_t streams, const engine::FrameMatrix& data,
               std::int64_t frames) {
  Result result;
  result.expected = streams * static_cast<std::uint64_t>(frames);
  const std::string input = "tcp://127.0.0.1:" + std::to_string(markerfill::test::free_tcp_port());
  const std::string output = "tcp://127.0.0.1:" + std::to_string(markerfill::test::free_tcp_port());
  // All producers share one address: lift the per-peer opening rate limit.
  markerfill::test::ChildProcess daemon =
      spawn({markerfilld, "--input", input, "--output", output, "--max-stream-opens-per-s", "0"});
  zmq::context_t context;
  zmq::socket_t sub(context, zmq::socket_type::sub);
  sub.set(zmq::sockopt::rcvhwm, 0);
  sub.set(zmq::sockopt::rcvtimeo, 100);
  sub.connect(output);
  sub.set(zmq::sockopt::subscribe, "");
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));  // the daemon binds; SUB joins
  std::vector<std::string> names;
  for (std::size_t s = 0; s < streams; ++s) names.push_back("bench" + std::to_string(s));
  const auto start = Clock::now();
  std::vector<std::thread> producers;
  for (std::size_t s = 0; s < streams; ++s) {
    producers.emplace_back([&, s] {
      zmq::socket_t push(context, zmq::socket_type::push);
      push.connect(input);
      std::vector<std::byte> bytes =
          metadata_bytes(names[s], static_cast<std::size_t>(data.cols() / 3));
      push.send(zmq::buffer(bytes.data(), bytes.size()));
      for (std::int64_t t = 0; t < frames; ++t) {
        std::this_thread::sleep_until(
            start + std::chrono::nanoseconds(static_cast<std::int64_t>(t * 1e9 / rate_hz)));
        frame_bytes(names[s], data, s, t, bytes);
        push.send(zmq::buffer(bytes.data(), bytes.size()));
      }
      bytes = end_bytes(names[s], frames);
      push.send(zmq::buffer(bytes.data(), bytes.size()));
      push.set(zmq::sockopt::linger, 5000);
    });
  }
  int ends = 0;
  const auto deadline = start + std::chrono::seconds(frames / 240 + 120);
  while (ends < static_cast<int>(streams) && Clock::now() < deadline) {
    zmq::message_t topic;
    zmq::message_t payload;
    if (!sub.recv(topic)) continue;
    if (!topic.more() || !sub.recv(payload)) continue;
    const std::string_view name(static_cast<const char*>(topic.data()), topic.size());
    if (name.ends_with("/eos") || name.ends_with("/live")) {
      count_frame(std::span(static_cast<const std::byte*>(payload.data()), payload.size()), result,
                  ends);
    }
  }
  result.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  for (std::thread& p : producers) p.join();
  stop(daemon);
  return result;
}

void print(const char* path, std::size_t streams, const Result& r) {
  std::printf(
      "%-6s %3zu streams: %8.0f live frames/s (%llu of %llu), append -> visible p50 %.2f ms "
      "p99 %.2f ms max %.2f ms\n",
      path, streams, static_cast<double>(r.received) / r.seconds,
      static_cast<unsigned long long>(r.received), static_cast<unsigned long long>(r.expected),
      r.latency.quantile_ns(0.5) * 1e-6, r.latency.quantile_ns(0.99) * 1e-6,
      static_cast<double>(r.latency.max_ns()) * 1e-6);
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  double seconds = 5.0;
  std::vector<std::size_t> counts = {1, 10, 50};
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--seconds") == 0 && i + 1 < argc) {
      seconds = std::atof(argv[++i]);
    } else if (std::strcmp(argv[i], "--streams") == 0 && i + 1 < argc) {
      counts.clear();
      std::stringstream list(argv[++i]);
      std::string item;
      while (std::getline(list, item, ',')) counts.push_back(std::stoul(item));
    } else {
      std::fprintf(stderr, "usage: %s [--seconds S] [--streams 1,10,50]\n", argv[0]);
      return 2;
    }
  }
  std::string source;
  const std::vector<bench::Recording> recordings = bench::load_complete_recordings(source);
  std::string description;
  engine::FrameMatrix data = bench::side_by_side(recordings, 50, 4000, description);
  bench::punch_gaps(data, 0.02, 7);
  const auto frames = static_cast<std::int64_t>(seconds * rate_hz);
  std::printf("%zu markers (%s), %lld frames per stream at 240 Hz, default settings\n",
              static_cast<std::size_t>(data.cols() / 3), description.c_str(),
              static_cast<long long>(frames));
  std::fflush(stdout);  // before the forks, which would print it again
  for (std::size_t streams : counts) {
    print("redis", streams, run_redis(MARKERFILLD_PATH, streams, data, frames));
    print("zeromq", streams, run_zmq(MARKERFILLD_PATH, streams, data, frames));
  }
  return 0;
}
