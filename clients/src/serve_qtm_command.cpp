#include "serve_qtm_command.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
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

  // Labels per metadata version (frames name the version their markers follow).
  std::map<std::uint32_t, Labels> labels;
  std::vector<std::string> served_labels;
  std::uint64_t frames_in = 0;
  std::uint64_t undecodable = 0;
  std::uint64_t without_metadata = 0;
  const QtmServerCounters& c = server.counters();
  auto status = [&](const char* when) {
    auto n = [](std::uint64_t v) { return static_cast<unsigned long long>(v); };
    std::fprintf(stderr,
                 "%s: %s%llu frames in, %llu clients (%llu now, %llu refused), %llu frames sent, "
                 "%llu dropped for slow clients, %llu commands (%llu refused), %llu malformed, "
                 "%llu stalled clients closed, %llu undecodable, %llu before their metadata\n",
                 me, when, n(frames_in), n(c.clients_accepted.load()), n(c.clients_now.load()),
                 n(c.clients_refused.load()), n(c.frames_sent.load()), n(c.frames_dropped.load()),
                 n(c.commands.load()), n(c.commands_refused.load()), n(c.malformed.load()),
                 n(c.clients_stalled.load()), n(undecodable), n(without_metadata));
  };

  StatusTicker status_ticker(args.status_period_s);
  PublishedMessage message;
  while (true) {
    const ReceiveOutcome outcome = receive_published(
        socket, Clock::now() + std::chrono::milliseconds(receive_slice_ms), message);
    if (outcome == ReceiveOutcome::interrupted) break;
    if (!args.quiet && status_ticker.due(Clock::now())) {
      status("");
    }
    if (outcome != ReceiveOutcome::message) continue;
    protocol::DecodeResult<protocol::Message> decoded = protocol::decode(message.payload);
    if (!decoded) {
      if (++undecodable <= 10) {
        std::fprintf(stderr, "%s: dropped an undecodable message on %s: %s\n", me,
                     message.topic.c_str(), protocol::to_string(decoded.error()));
      }
      continue;
    }
    if (auto* meta = std::get_if<protocol::MetadataMessage>(&*decoded)) {
      labels[meta->metadata_version] = Labels{meta->marker_names, meta->rate_hz};
      // Keep the few newest versions: frames in flight may still name the one before.
      while (labels.size() > 4) labels.erase(labels.begin());
      // Clients may read the parameters before the first frame, as from QTM.
      served_labels = meta->marker_names;
      server.publish_parameters(meta->marker_names, meta->rate_hz);
      continue;
    }
    if (std::holds_alternative<protocol::EndOfStreamMessage>(*decoded)) {
      server.publish_end();
      continue;
    }
    auto* frame = std::get_if<protocol::FrameMessage>(&*decoded);
    if (frame == nullptr) continue;
    ++frames_in;
    const auto known = labels.find(frame->metadata_version);
    if (known == labels.end() || known->second.names.size() != frame->marker_count()) {
      ++without_metadata;
      continue;
    }
    // A frame still in flight under labels that are no longer served would be mislabelled.
    if (known->second.names != served_labels) {
      ++without_metadata;
      continue;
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
    server.publish_frame(std::move(out));
  }
  server.stop();
  if (!args.quiet) status("end: ");
  return 0;
}

}  // namespace markerfill::clients
