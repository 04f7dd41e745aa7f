#include "daemon_harness.hpp"

#include <atomic>
#include <chrono>
#include <cmath>
#include <fstream>
#include <random>
#include <thread>
#include <vector>
#include <zmq.hpp>

#include "markerfill/protocol/dispatch.hpp"
#include "markerfill/protocol/topic.hpp"
#include "markerfill/server/clock.hpp"
#include "markerfill/server/daemon.hpp"

namespace markerfill::bench {
namespace {

constexpr const char* stream_name = "bench";

class Counter final : public protocol::MessageHandler {
 public:
  void on_frame(const protocol::MessageHeader& /*header*/, protocol::FrameMessage& f) override {
    std::uint64_t& next = f.smoothed ? next_smoothed : next_live;
    std::uint64_t& lost = f.smoothed ? smoothed_lost : live_lost;
    if (f.sequence > next) lost += f.sequence - next;
    next = f.sequence + 1;
    if (f.smoothed) {
      ++smoothed;
    } else {
      ++live;
      subscriber_live.record(server::wall_time_ns() - f.capture_time_ns);
    }
  }
  void on_end_of_stream(const protocol::MessageHeader& /*header*/,
                        protocol::EndOfStreamMessage& /*eos*/) override {
    ended = true;
  }
  void on_status(const protocol::MessageHeader& header, protocol::StatusMessage&) override {
    if (header.stream.empty()) saw_daemon_status = true;
  }

  std::uint64_t live = 0, smoothed = 0, next_live = 0, next_smoothed = 0;
  std::uint64_t live_lost = 0, smoothed_lost = 0;
  protocol::LatencyHistogram subscriber_live;
  bool ended = false;
  std::atomic<bool> saw_daemon_status{false};
};

// Receives one [topic, payload] message; false on timeout.
bool receive(zmq::socket_t& socket, std::vector<std::byte>& payload, int timeout_ms) {
  zmq_pollitem_t item{socket.handle(), 0, ZMQ_POLLIN, 0};
  if (zmq::poll(&item, 1, std::chrono::milliseconds(timeout_ms)) <= 0) return false;
  zmq::message_t part;
  int index = 0;
  payload.clear();
  do {
    if (!socket.recv(part, zmq::recv_flags::none)) return false;
    if (index == 1) {
      const auto* p = static_cast<const std::byte*>(part.data());
      payload.assign(p, p + part.size());
    }
    ++index;
  } while (part.more());
  return index == 2;
}

}  // namespace

std::int64_t resident_bytes() {
  std::ifstream in("/proc/self/status");
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stoll(line.substr(6)) * 1024;
  }
  return 0;
}

DaemonRunResult run_daemon(const DaemonRunSpec& spec) {
  DaemonRunResult result;
  server::Config config = spec.config;
  config.input_endpoint = "tcp://127.0.0.1:*";
  config.output_endpoint = "tcp://127.0.0.1:*";
  config.handle_signals = false;
  config.log_level = "warn";
  server::Daemon daemon(config);
  if (const auto error = daemon.bind(); !error) {
    result.problem = error.error().message;
    return result;
  }
  std::thread daemon_thread([&] { daemon.run(); });

  zmq::context_t context(1);
  zmq::socket_t sub(context, zmq::socket_type::sub);
  sub.set(zmq::sockopt::rcvhwm, 0);
  sub.set(zmq::sockopt::linger, 0);
  sub.set(zmq::sockopt::subscribe, protocol::stream_subscription_prefix(stream_name));
  sub.set(zmq::sockopt::subscribe, std::string(protocol::daemon_status_topic));
  sub.connect(daemon.output_endpoint());
  Counter counter;
  protocol::FrameMessage scratch;
  std::vector<std::byte> payload;
  // The daemon answers a $daemon/status subscription at once: then ours are in place.
  for (int i = 0; i < 100 && !counter.saw_daemon_status; ++i) {
    if (receive(sub, payload, 100)) protocol::dispatch(payload, counter, scratch);
  }
  if (!counter.saw_daemon_status) {
    daemon.request_stop();
    daemon_thread.join();
    result.problem = "subscriber did not connect";
    return result;
  }

  std::thread subscriber([&] {
    int idle_ms = 0;
    while (!counter.ended && idle_ms < 300000) {
      if (receive(sub, payload, 100)) {
        idle_ms = 0;
        protocol::dispatch(payload, counter, scratch);
      } else {
        idle_ms += 100;
      }
    }
  });

  zmq::socket_t push(context, zmq::socket_type::push);
  push.set(zmq::sockopt::sndhwm, 1000);
  push.set(zmq::sockopt::linger, 2000);
  push.connect(daemon.input_endpoint());
  const Eigen::Index markers = spec.frames_mm.cols() / 3;
  std::vector<std::byte> bytes;
  protocol::MetadataMessage metadata;
  metadata.stream = stream_name;
  metadata.metadata_version = 1;
  metadata.rate_hz = spec.stream_rate_hz;
  for (Eigen::Index m = 0; m < markers; ++m) {
    std::string name = "M";  // not "M" + to_string: GCC 12 -Wrestrict false positive at -O3
    name += std::to_string(m);
    metadata.marker_names.push_back(name);
  }
  (void)protocol::encode(metadata, bytes);
  (void)push.send(zmq::const_buffer(bytes.data(), bytes.size()), zmq::send_flags::none);

  protocol::FrameMessage frame;
  frame.stream = stream_name;
  frame.metadata_version = 1;
  frame.positions_mm.resize(static_cast<std::size_t>(3 * markers));
  frame.states.assign(static_cast<std::size_t>(markers), protocol::MarkerState::unset);
  using Clock = std::chrono::steady_clock;
  const Clock::time_point start = Clock::now();
  for (std::int64_t t = 0; t < spec.frames; ++t) {
    if (spec.send_rate_hz > 0.0) {
      std::this_thread::sleep_until(
          start + std::chrono::duration_cast<Clock::duration>(
                      std::chrono::duration<double>(static_cast<double>(t) / spec.send_rate_hz)));
    }
    const Eigen::Index row = t % spec.frames_mm.rows();
    for (Eigen::Index c = 0; c < 3 * markers; ++c) {
      frame.positions_mm[static_cast<std::size_t>(c)] = spec.frames_mm(row, c);
    }
    frame.sequence = static_cast<std::uint64_t>(t);
    frame.source_frame = t;
    frame.capture_time_ns = server::wall_time_ns();
    (void)protocol::encode(frame, bytes);
    (void)push.send(zmq::const_buffer(bytes.data(), bytes.size()), zmq::send_flags::none);
    ++result.sent;
    if (spec.progress && spec.progress_every > 0 && (t + 1) % spec.progress_every == 0) {
      spec.progress(t + 1);
    }
  }
  protocol::EndOfStreamMessage eos;
  eos.stream = stream_name;
  eos.frame_count = static_cast<std::uint64_t>(spec.frames);
  (void)protocol::encode(eos, bytes);
  (void)push.send(zmq::const_buffer(bytes.data(), bytes.size()), zmq::send_flags::none);
  subscriber.join();
  result.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  daemon.request_stop();
  daemon_thread.join();

  const auto expected = static_cast<std::uint64_t>(spec.frames);
  result.live_received = counter.live;
  result.smoothed_received = counter.smoothed;
  result.live_lost = counter.live_lost + (expected - std::min(expected, counter.next_live));
  result.smoothed_lost =
      counter.smoothed_lost + (expected - std::min(expected, counter.next_smoothed));
  result.subscriber_live = counter.subscriber_live;
  if (auto it = daemon.streams().find(stream_name); it != daemon.streams().end()) {
    result.daemon_live = it->second->live_latency();
    const nlohmann::json details = it->second->details();
    result.refits = details["model"]["refits"].get<std::int64_t>();
    result.model_version = details["model"]["version"].get<std::int64_t>();
  }
  result.ok = counter.ended;
  if (!counter.ended) result.problem = "no end of stream within 300 s of silence";
  return result;
}

}  // namespace markerfill::bench
