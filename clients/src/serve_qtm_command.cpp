#include "serve_qtm_command.hpp"

#include <atomic>
#include <boost/asio/posix/stream_descriptor.hpp>
#include <boost/asio/post.hpp>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <span>
#include <string_view>
#include <thread>
#include <variant>
#include <vector>
#include <zmq.hpp>

#include "markerfill/protocol/codec.hpp"
#include "markerfill/protocol/frame.hpp"
#include "markerfill/protocol/metadata.hpp"
#include "markerfill/protocol/topic.hpp"
#include "qtm_server.hpp"

namespace markerfill::clients {

namespace {

const char* const me = "markerfill serve qtm";
using Clock = std::chrono::steady_clock;

struct Labels {
  std::vector<std::string> names;
  double rate_hz = 0.0;
};

// Written on the server's I/O thread, read by the status line.
struct FeedCounters {
  std::atomic<std::uint64_t> frames_in{0};
  std::atomic<std::uint64_t> undecodable{0};
  std::atomic<std::uint64_t> without_metadata{0};
};

// Messages read per handler before other work of the I/O thread (client commands, write
// completions) gets its turn.
constexpr int max_messages_per_turn = 64;

// Reads the daemon's messages on the server's I/O thread and publishes them there: the SUB
// socket's ZMQ_FD waits in the server's reactor, so a frame reaches the TCP clients with no
// hand-off between our threads. Every member function runs on the I/O thread.
class Feed {
 public:
  Feed(zmq::socket_t& socket, QtmServer& server, FeedCounters& counters)
      : socket_(socket), server_(server), counters_(counters), descriptor_(server.io_context()) {}
  ~Feed() { release(); }
  Feed(const Feed&) = delete;
  Feed& operator=(const Feed&) = delete;

  void start() {
    descriptor_.assign(socket_.get(zmq::sockopt::fd));
    take_ready();
  }

  void stop() {
    stopped_ = true;
    release();
  }

 private:
  // The descriptor is ZeroMQ's: taken out of the reactor, never closed here.
  void release() {
    if (descriptor_.is_open()) (void)descriptor_.release();
  }

  // ZMQ_FD only signals a change of ZMQ_EVENTS (edge-triggered), so the socket is read until
  // ZMQ_EVENTS has no POLLIN before waiting again: a message left behind would wait for the next.
  void take_ready() {
    for (int taken = 0; !stopped_; ++taken) {
      if (!readable()) {
        descriptor_.async_wait(boost::asio::posix::descriptor_base::wait_read,
                               [this](const boost::system::error_code& error) {
                                 if (!error && !stopped_) take_ready();
                               });
        return;
      }
      if (taken == max_messages_per_turn) {
        boost::asio::post(server_.io_context(), [this] { take_ready(); });
        return;
      }
      receive_one();
    }
  }

  bool readable() {
    while (true) {
      try {
        return (socket_.get(zmq::sockopt::events) & ZMQ_POLLIN) != 0;
      } catch (const zmq::error_t& e) {
        if (e.num() == EINTR) continue;
        std::fprintf(stderr, "%s: cannot read from the daemon: %s\n", me, e.what());
        stop();
        return false;
      }
    }
  }

  // One part without waiting (false when none is queued); a signal does not split a message.
  bool receive_part(zmq::message_t& part) {
    while (true) {
      try {
        return socket_.recv(part, zmq::recv_flags::dontwait).has_value();
      } catch (const zmq::error_t& e) {
        if (e.num() != EINTR) throw;
      }
    }
  }

  void receive_one() {
    try {
      if (!receive_part(topic_)) return;
      // The remaining parts of a multi-part message arrive atomically with the first.
      std::size_t parts = 1;
      bool more = topic_.more();
      while (more) {
        zmq::message_t& into = parts == 1 ? payload_ : extra_;
        if (!receive_part(into)) break;
        ++parts;
        more = into.more();
      }
      if (parts != 2) return;  // not a [topic, payload] message of the daemon's
    } catch (const zmq::error_t& e) {
      std::fprintf(stderr, "%s: cannot read from the daemon: %s\n", me, e.what());
      stop();
      return;
    }
    handle(std::string_view(static_cast<const char*>(topic_.data()), topic_.size()),
           std::span<const std::byte>(static_cast<const std::byte*>(payload_.data()),
                                      payload_.size()));
  }

  void handle(std::string_view topic, std::span<const std::byte> payload) {
    protocol::DecodeResult<protocol::Message> decoded = protocol::decode(payload);
    if (!decoded) {
      if (counters_.undecodable.fetch_add(1, std::memory_order_relaxed) < 10) {
        std::fprintf(stderr, "%s: dropped an undecodable message on %.*s: %s\n", me,
                     static_cast<int>(topic.size()), topic.data(),
                     protocol::to_string(decoded.error()));
      }
      return;
    }
    if (auto* meta = std::get_if<protocol::MetadataMessage>(&*decoded)) {
      labels_[meta->metadata_version] = Labels{meta->marker_names, meta->rate_hz};
      // Keep the few newest versions: frames in flight may still name the one before.
      while (labels_.size() > 4) labels_.erase(labels_.begin());
      // Clients may read the parameters before the first frame, as from QTM.
      served_labels_ = meta->marker_names;
      server_.publish_parameters(meta->marker_names, meta->rate_hz);
      return;
    }
    if (std::holds_alternative<protocol::EndOfStreamMessage>(*decoded)) {
      server_.publish_end();
      return;
    }
    auto* frame = std::get_if<protocol::FrameMessage>(&*decoded);
    if (frame == nullptr) return;
    counters_.frames_in.fetch_add(1, std::memory_order_relaxed);
    const auto known = labels_.find(frame->metadata_version);
    if (known == labels_.end() || known->second.names.size() != frame->marker_count()) {
      counters_.without_metadata.fetch_add(1, std::memory_order_relaxed);
      return;
    }
    // A frame still in flight under labels that are no longer served would be mislabelled.
    if (known->second.names != served_labels_) {
      counters_.without_metadata.fetch_add(1, std::memory_order_relaxed);
      return;
    }
    auto out = std::make_shared<QtmFrame>();
    out->frame_number = static_cast<std::uint32_t>(frame->source_frame);
    out->timestamp_us =
        frame->capture_time_ns > 0 ? static_cast<std::uint64_t>(frame->capture_time_ns / 1000) : 0;
    const std::size_t markers = frame->marker_count();
    out->xyz_mm.resize(3 * markers);
    out->residual_mm.resize(markers);
    for (std::size_t i = 0; i < 3 * markers; ++i) {
      out->xyz_mm[i] = static_cast<float>(frame->positions_mm[i]);
    }
    for (std::size_t k = 0; k < markers; ++k) {
      out->residual_mm[k] = frame->has_sd() ? frame->sd_mm[k] : std::nanf("");
    }
    server_.publish_frame(std::move(out));
  }

  zmq::socket_t& socket_;
  QtmServer& server_;
  FeedCounters& counters_;
  boost::asio::posix::stream_descriptor descriptor_;
  zmq::message_t topic_;
  zmq::message_t payload_;
  zmq::message_t extra_;
  // Labels per metadata version (frames name the version their markers follow).
  std::map<std::uint32_t, Labels> labels_;
  std::vector<std::string> served_labels_;
  bool stopped_ = false;
};

}  // namespace

CLI::App* add_serve_qtm_command(CLI::App& serve, ServeQtmArgs& args) {
  CLI::App* cmd = serve.add_subcommand(
      "qtm", "Serve one stream of markerfilld over the Qualisys Track Manager RT protocol.");
  cmd->footer(
      "Example (QTM clients connect to this machine as if it ran QTM):\n"
      "  markerfill serve qtm --from tcp://127.0.0.1:5556 --stream subject1 --port 22223\n"
      "Little-endian RT protocol 1.8-1.28 over TCP: Version, QTMVersion, ByteOrder, GetState,\n"
      "GetParameters General 3D, GetCurrentFrame, StreamFrames AllFrames | Frequency:n |\n"
      "FrequencyDivisor:n with 3D, 3DRes, 3DNoLabels, StreamFrames Stop, Quit. Positions in mm,\n"
      "NaN = no estimate; the 3D residual is the filled sample's sd (mm, NaN = none).\n"
      "SDKs that take QTM's base port (22222) connect to base + 1: give them --port - 1.");
  cmd->add_option("--from", args.endpoint,
                  "The daemon's output endpoint, e.g. tcp://127.0.0.1:5556")
      ->required();
  cmd->add_option("--stream", args.stream, "Stream name")->required()->check(stream_name_check());
  cmd->add_option("--port", args.port, "TCP port QTM clients connect to (little endian)")
      ->capture_default_str()
      ->check(CLI::Range(0, 65535));
  cmd->add_option("--bind", args.bind, "Address to listen on")->capture_default_str();
  cmd->add_flag("--live", args.live,
                "Serve the causal filter's frames (lowest latency) instead of the smoothed ones");
  cmd->add_option("--axis-upwards", args.axis_upwards,
                  "The up axis the 3D parameters announce (+X -X +Y -Y +Z -Z)")
      ->capture_default_str()
      ->check(CLI::IsMember({"+X", "-X", "+Y", "-Y", "+Z", "-Z"}));
  cmd->add_option("--queue-frames", args.queue_frames,
                  "Frames queued per client before new ones are dropped for it")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  cmd->add_option("--max-clients", args.max_clients, "Clients served at once")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  cmd->add_option("--status-period", args.status_period_s,
                  "Seconds between status lines on stderr (0 = at exit only)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_flag("-q,--quiet", args.quiet, "No status lines (faults are still reported)");
  add_curve_options(*cmd, args.curve);
  return cmd;
}

int run_serve_qtm_command(const ServeQtmArgs& args) {
  install_interrupt_handlers();
  zmq::context_t context(1);
  const std::string frame_topic = protocol::topic(
      args.stream, args.live ? protocol::TopicKind::live : protocol::TopicKind::smoothed);
  Expected<zmq::socket_t, Error> opened =
      open_subscriber(context, args.endpoint, args.curve,
                      {frame_topic, protocol::topic(args.stream, protocol::TopicKind::meta),
                       protocol::topic(args.stream, protocol::TopicKind::eos)},
                      SubscriberQueue::bounded);
  if (!opened) {
    std::fprintf(stderr, "%s: %s\n", me, opened.error().message.c_str());
    return 2;
  }
  zmq::socket_t& socket = *opened;

  QtmServerOptions options;
  options.axis_upwards = args.axis_upwards;
  options.queue_frames = static_cast<std::size_t>(args.queue_frames);
  options.max_clients = static_cast<std::size_t>(args.max_clients);
  QtmServer server(options);
  if (auto started = server.start(args.bind, static_cast<std::uint16_t>(args.port)); !started) {
    std::fprintf(stderr, "%s: %s\n", me, started.error().message.c_str());
    return 1;
  }
  if (!args.quiet) {
    std::fprintf(stderr, "%s: serving %s of %s on %s:%u\n", me, frame_topic.c_str(),
                 args.endpoint.c_str(), args.bind.c_str(), static_cast<unsigned>(server.port()));
  }

  FeedCounters fed;
  const QtmServerCounters& c = server.counters();
  auto status = [&](const char* when) {
    auto n = [](std::uint64_t v) { return static_cast<unsigned long long>(v); };
    std::fprintf(stderr,
                 "%s: %s%llu frames in, %llu clients (%llu now, %llu refused), %llu frames sent, "
                 "%llu dropped for slow clients, %llu commands (%llu refused), %llu malformed, "
                 "%llu stalled clients closed, %llu undecodable, %llu before their metadata\n",
                 me, when, n(fed.frames_in.load()), n(c.clients_accepted.load()),
                 n(c.clients_now.load()), n(c.clients_refused.load()), n(c.frames_sent.load()),
                 n(c.frames_dropped.load()), n(c.commands.load()), n(c.commands_refused.load()),
                 n(c.malformed.load()), n(c.clients_stalled.load()), n(fed.undecodable.load()),
                 n(fed.without_metadata.load()));
  };

  // From here the socket belongs to the server's I/O thread until the feed stops.
  Feed feed(socket, server, fed);
  boost::asio::post(server.io_context(), [&feed] { feed.start(); });
  StatusTicker status_ticker(args.status_period_s);
  while (!interrupted()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(receive_slice_ms));
    if (!args.quiet && status_ticker.due(Clock::now())) status("");
  }
  // Handlers run in order: the feed stops before the server's shutdown, which joins the thread.
  boost::asio::post(server.io_context(), [&feed] { feed.stop(); });
  server.stop();
  if (!args.quiet) status("end: ");
  return 0;
}

}  // namespace markerfill::clients
