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

// The ZeroMQ floor: the daemon's sockets and loop shape (PULL in, XPUB out, one poll loop) with
// no engine: each input frame is decoded, held for compute_ns by a busy wait (the engine's time;
// while it runs, the thread that delivered the frame goes idle, as with the daemon), re-encoded
// and published as live and then as smoothed; receive → live publish is timed as the daemon
// times it.
class FloorRelay {
 public:
  explicit FloorRelay(std::int64_t compute_ns)
      : compute_ns_(compute_ns),
        input_(context_, zmq::socket_type::pull),
        output_(context_, zmq::socket_type::xpub) {
    input_.set(zmq::sockopt::rcvhwm, 0);
    output_.set(zmq::sockopt::sndhwm, 0);
    output_.set(zmq::sockopt::linger, 0);
    input_.bind("tcp://127.0.0.1:*");
    output_.bind("tcp://127.0.0.1:*");
  }

  [[nodiscard]] std::string input_endpoint() const {
    return input_.get(zmq::sockopt::last_endpoint);
  }
  [[nodiscard]] std::string output_endpoint() const {
    return output_.get(zmq::sockopt::last_endpoint);
  }
  void request_stop() { stop_ = true; }
  [[nodiscard]] const protocol::LatencyHistogram& live_latency() const { return live_latency_; }

  void run() {
    zmq_pollitem_t items[] = {{input_.handle(), 0, ZMQ_POLLIN, 0},
                              {output_.handle(), 0, ZMQ_POLLIN, 0}};
    zmq::message_t message;
    protocol::FrameMessage frame;
    std::vector<std::byte> bytes;
    const std::string live = protocol::topic(stream_name, protocol::TopicKind::live);
    const std::string smoothed = protocol::topic(stream_name, protocol::TopicKind::smoothed);
    const std::string eos = protocol::topic(stream_name, protocol::TopicKind::eos);
    while (!stop_) {
      zmq::poll(items, 2, std::chrono::milliseconds(50));
      if ((items[1].revents & ZMQ_POLLIN) != 0) {
        while (output_.recv(message, zmq::recv_flags::dontwait)) {
          protocol::StatusMessage status;  // answers a subscription as the daemon does
          (void)protocol::encode(status, bytes);
          publish(protocol::daemon_status_topic, bytes);
        }
      }
      if ((items[0].revents & ZMQ_POLLIN) == 0) continue;
      while (input_.recv(message, zmq::recv_flags::dontwait)) {
        const std::int64_t received_ns = server::steady_time_ns();
        const std::span<const std::byte> in(static_cast<const std::byte*>(message.data()),
                                            message.size());
        const auto header = protocol::peek_header(in);
        if (!header) continue;
        if (header->type == protocol::MessageType::end_of_stream) {
          publish(eos, in);
          continue;
        }
        if (header->type != protocol::MessageType::frame) continue;
        if (!protocol::decode_frame_into(in, frame)) continue;
        while (server::steady_time_ns() - received_ns < compute_ns_) {
        }
        frame.sd_mm.assign(frame.states.size(), 1.0F);  // the daemon's frames carry an sd block
        frame.smoothed = false;
        frame.publish_time_ns = server::wall_time_ns();
        (void)protocol::encode(frame, bytes);
        publish(live, bytes);
        live_latency_.record(server::steady_time_ns() - received_ns);
        frame.smoothed = true;
        (void)protocol::encode(frame, bytes);
        publish(smoothed, bytes);
      }
    }
  }

 private:
  void publish(std::string_view topic, std::span<const std::byte> payload) {
    if (output_.send(zmq::const_buffer(topic.data(), topic.size()),
                     zmq::send_flags::sndmore | zmq::send_flags::dontwait)) {
      (void)output_.send(zmq::const_buffer(payload.data(), payload.size()),
                         zmq::send_flags::dontwait);
    }
  }

  std::int64_t compute_ns_;
  zmq::context_t context_{1};
  zmq::socket_t input_;
  zmq::socket_t output_;
  std::atomic<bool> stop_{false};
  protocol::LatencyHistogram live_latency_;
};

// The run against either server: the Daemon, or the FloorRelay.
template <typename Server>
void drive(Server& server, const DaemonRunSpec& spec, DaemonRunResult& result, Counter& counter) {
  std::thread server_thread([&] { server.run(); });

  zmq::context_t context(1);
  zmq::socket_t sub(context, zmq::socket_type::sub);
  sub.set(zmq::sockopt::rcvhwm, 0);
  sub.set(zmq::sockopt::linger, 0);
  sub.set(zmq::sockopt::subscribe, protocol::stream_subscription_prefix(stream_name));
  sub.set(zmq::sockopt::subscribe, std::string(protocol::daemon_status_topic));
  sub.connect(server.output_endpoint());
  protocol::FrameMessage scratch;
  std::vector<std::byte> payload;
  // The daemon answers a $daemon/status subscription at once: then ours are in place.
  for (int i = 0; i < 100 && !counter.saw_daemon_status; ++i) {
    if (receive(sub, payload, 100)) protocol::dispatch(payload, counter, scratch);
  }
  if (!counter.saw_daemon_status) {
    server.request_stop();
    server_thread.join();
    result.problem = "subscriber did not connect";
    return;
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
  push.connect(server.input_endpoint());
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
  server.request_stop();
  server_thread.join();

  const auto expected = static_cast<std::uint64_t>(spec.frames);
  result.live_received = counter.live;
  result.smoothed_received = counter.smoothed;
  result.live_lost = counter.live_lost + (expected - std::min(expected, counter.next_live));
  result.smoothed_lost =
      counter.smoothed_lost + (expected - std::min(expected, counter.next_smoothed));
  result.subscriber_live = counter.subscriber_live;
  result.ok = counter.ended;
  if (!counter.ended) result.problem = "no end of stream within 300 s of silence";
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
  Counter counter;
  drive(daemon, spec, result, counter);
  if (auto it = daemon.streams().find(stream_name); it != daemon.streams().end()) {
    result.daemon_live = it->second->live_latency();
    const nlohmann::json details = it->second->details();
    result.refits = details["model"]["refits"].get<std::int64_t>();
    result.model_version = details["model"]["version"].get<std::int64_t>();
  }
  return result;
}

DaemonRunResult run_zmq_floor(const DaemonRunSpec& spec, std::int64_t compute_ns) {
  DaemonRunResult result;
  FloorRelay relay(compute_ns);
  Counter counter;
  drive(relay, spec, result, counter);
  result.daemon_live = relay.live_latency();
  return result;
}

}  // namespace markerfill::bench
