#include "bridge_natnet_command.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <vector>
#include <zmq.hpp>

#include "markerfill/bridges/natnet_decoder.hpp"
#include "markerfill/bridges/natnet_mapping.hpp"
#include "markerfill/protocol/end_of_stream.hpp"
#include "markerfill/protocol/frame.hpp"
#include "markerfill/protocol/metadata.hpp"

namespace markerfill::clients {

namespace natnet = bridges::natnet;

namespace {

const char* const me = "markerfill bridge natnet";
using Clock = std::chrono::steady_clock;

// Room for bursts of frames while we send to the daemon (a frame of 100 markers is ~2.5 kB).
constexpr int receive_buffer_bytes = 4 << 20;

// The client version we announce: the newest layout we decode.
const natnet::Version our_version{natnet::newest_known_major, 1, 0, 0};

class UdpSocket {
 public:
  UdpSocket() : fd_(::socket(AF_INET, SOCK_DGRAM, 0)) {}
  ~UdpSocket() {
    if (fd_ >= 0) ::close(fd_);
  }
  UdpSocket(const UdpSocket&) = delete;
  UdpSocket& operator=(const UdpSocket&) = delete;
  [[nodiscard]] int fd() const { return fd_; }

  // "" on success, else the reason.
  std::string bind(in_addr address, std::uint16_t port, bool reuse) {
    if (fd_ < 0) return std::strerror(errno);
    const int one = 1;
    if (reuse) ::setsockopt(fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &receive_buffer_bytes, sizeof receive_buffer_bytes);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr = address;
    a.sin_port = htons(port);
    if (::bind(fd_, reinterpret_cast<const sockaddr*>(&a), sizeof a) != 0) {
      return std::strerror(errno);
    }
    return {};
  }

  std::string join(in_addr group, in_addr interface_address) {
    ip_mreq request{};
    request.imr_multiaddr = group;
    request.imr_interface = interface_address;
    if (::setsockopt(fd_, IPPROTO_IP, IP_ADD_MEMBERSHIP, &request, sizeof request) != 0) {
      return std::strerror(errno);
    }
    return {};
  }

  bool send_to(const std::vector<std::byte>& bytes, const sockaddr_in& to) {
    return ::sendto(fd_, bytes.data(), bytes.size(), 0, reinterpret_cast<const sockaddr*>(&to),
                    sizeof to) == static_cast<ssize_t>(bytes.size());
  }

  // One datagram (non-blocking); empty optional when none is queued.
  std::optional<std::size_t> receive(std::vector<std::byte>& buffer, sockaddr_in& from) {
    socklen_t length = sizeof from;
    const ssize_t n = ::recvfrom(fd_, buffer.data(), buffer.size(), MSG_DONTWAIT,
                                 reinterpret_cast<sockaddr*>(&from), &length);
    if (n < 0) return std::nullopt;
    return static_cast<std::size_t>(n);
  }

 private:
  int fd_;
};

std::optional<in_addr> parse_ipv4(const std::string& text) {
  in_addr a{};
  if (::inet_pton(AF_INET, text.c_str(), &a) != 1) return std::nullopt;
  return a;
}

struct Counters {
  std::uint64_t frames_in = 0;
  std::uint64_t frames_sent = 0;
  std::uint64_t malformed = 0;
  std::uint64_t daemon_busy = 0;  // frames the daemon did not take at once (dropped)
  std::uint64_t duplicates = 0;   // a frame number seen again (multicast on two interfaces)
  std::uint64_t restarts = 0;     // the source's frame numbers went back: a new session
  std::uint64_t unknown_markers = 0;
  std::uint64_t source_filled = 0;
  std::uint64_t occluded = 0;
  std::uint64_t definitions = 0;  // model definitions received
  std::uint64_t metadata_sent = 0;
};

void print_status(const Counters& c, const char* when) {
  std::fprintf(
      stderr,
      "%s: %s%llu frames in, %llu sent, %llu malformed, %llu dropped (daemon busy), "
      "%llu duplicate, %llu restarts, %llu unknown markers, %llu occluded, %llu "
      "source-filled, %llu model definitions, %llu metadata\n",
      me, when, static_cast<unsigned long long>(c.frames_in),
      static_cast<unsigned long long>(c.frames_sent), static_cast<unsigned long long>(c.malformed),
      static_cast<unsigned long long>(c.daemon_busy), static_cast<unsigned long long>(c.duplicates),
      static_cast<unsigned long long>(c.restarts),
      static_cast<unsigned long long>(c.unknown_markers),
      static_cast<unsigned long long>(c.occluded), static_cast<unsigned long long>(c.source_filled),
      static_cast<unsigned long long>(c.definitions),
      static_cast<unsigned long long>(c.metadata_sent));
}

}  // namespace

CLI::App* add_bridge_natnet_command(CLI::App& bridge, BridgeNatNetArgs& args) {
  CLI::App* cmd = bridge.add_subcommand(
      "natnet",
      "Receive OptiTrack NatNet (Motive) frames and stream the labelled markers to markerfilld.");
  cmd->footer(
      "Example (Motive streaming on 192.168.0.106, multicast, this machine 192.168.0.100):\n"
      "  markerfill bridge natnet --server 192.168.0.106 --local 192.168.0.100 \\\n"
      "      --to tcp://127.0.0.1:5555 --stream motive\n"
      "Markers are named Model:Marker from Motive's model definitions, in metres on the wire\n"
      "and millimetres on ours; occluded markers are sent as missing, markers Motive\n"
      "solved from its model as source_filled (see --source-filled).");
  cmd->add_option("--server", args.server, "The NatNet server's IPv4 address")->required();
  cmd->add_option("--local", args.local, "Our IPv4 address on the capture network")
      ->capture_default_str();
  cmd->add_option("--multicast", args.multicast,
                  "Receive frames from this multicast group (default: as the server announces, "
                  "239.255.42.99)");
  cmd->add_flag("--unicast", args.unicast, "Receive frames by unicast");
  cmd->add_option("--command-port", args.command_port, "The server's command port")
      ->capture_default_str()
      ->check(CLI::Range(1, 65535));
  cmd->add_option("--data-port", args.data_port,
                  "The data port (default: as the server announces, 1511)")
      ->check(CLI::Range(0, 65535));
  cmd->add_option("--to", args.endpoint, "The daemon's input endpoint, e.g. tcp://127.0.0.1:5555")
      ->required();
  cmd->add_option("--stream", args.stream, "Stream name")->required()->check(stream_name_check());
  cmd->add_option("--rate", args.rate_hz, "Frame rate in Hz (default: asked of the server)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--source-filled", args.source_filled,
                  "Markers Motive solved from its model (ModelSolved, no point cloud): source "
                  "(sent and published as source_filled), missing (markerfill fills them) or "
                  "observed (Motive's estimate as a measurement)")
      ->capture_default_str()
      ->check(CLI::IsMember({"source", "missing", "observed"}));
  cmd->add_option("--metadata-period", args.metadata_period_s,
                  "Seconds between repeated Metadata messages")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--status-period", args.status_period_s,
                  "Seconds between status lines on stderr (0 = at exit only)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--timeout-ms", args.timeout_ms,
                  "Wait this long for the server's answers and for the daemon")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--frames", args.max_frames, "Stop after this many frames")
      ->check(CLI::PositiveNumber);
  cmd->add_flag("-q,--quiet", args.quiet, "No status lines (faults are still reported)");
  add_curve_options(*cmd, args.curve);
  return cmd;
}

int run_bridge_natnet_command(const BridgeNatNetArgs& args) {
  const std::optional<in_addr> server = parse_ipv4(args.server);
  const std::optional<in_addr> local = parse_ipv4(args.local);
  if (!server || !local) {
    std::fprintf(stderr, "%s: --%s '%s' is not an IPv4 address\n", me, server ? "local" : "server",
                 (server ? args.local : args.server).c_str());
    return 2;
  }
  std::optional<in_addr> group_override;
  if (!args.multicast.empty()) {
    group_override = parse_ipv4(args.multicast);
    if (!group_override || (ntohl(group_override->s_addr) >> 28) != 0xE) {
      std::fprintf(stderr, "%s: --multicast '%s' is not an IPv4 multicast group\n", me,
                   args.multicast.c_str());
      return 2;
    }
    if (args.unicast) {
      std::fprintf(stderr, "%s: --multicast and --unicast exclude each other\n", me);
      return 2;
    }
  }
  natnet::SourceFilledPolicy policy = natnet::SourceFilledPolicy::source_filled;
  if (args.source_filled == "observed") policy = natnet::SourceFilledPolicy::observed;
  if (args.source_filled == "missing") policy = natnet::SourceFilledPolicy::missing;

  install_interrupt_handlers();
  zmq::context_t context(1);
  const int timeout_ms = static_cast<int>(std::min<long>(args.timeout_ms, 1L << 30));
  Expected<zmq::socket_t, Error> pusher =
      open_pusher(context, args.endpoint, args.curve, 1000, timeout_ms);
  if (!pusher) {
    std::fprintf(stderr, "%s: %s\n", me, pusher.error().message.c_str());
    return 2;
  }
  zmq::socket_t& push = *pusher;

  UdpSocket command;
  if (std::string e = command.bind(*local, 0, false); !e.empty()) {
    std::fprintf(stderr, "%s: cannot open a command socket on %s: %s\n", me, args.local.c_str(),
                 e.c_str());
    return 1;
  }
  sockaddr_in server_command{};
  server_command.sin_family = AF_INET;
  server_command.sin_addr = *server;
  server_command.sin_port = htons(static_cast<std::uint16_t>(args.command_port));

  std::vector<std::byte> buffer(65536);
  std::optional<natnet::ServerInfo> info;
  std::optional<float> server_rate;
  std::optional<natnet::ModelDefinitions> definitions;
  Counters counters;

  auto malformed = [&](const char* what, std::size_t bytes, natnet::DecodeError e) {
    ++counters.malformed;
    std::fprintf(stderr, "%s: dropped a malformed %s packet (%zu bytes): %s\n", me, what, bytes,
                 natnet::to_string(e));
  };

  // Handles a command-port reply; true when it was one we asked for.
  auto take_reply = [&](std::span<const std::byte> datagram) {
    natnet::Result<natnet::Packet> packet = natnet::split_packet(datagram);
    if (!packet) {
      malformed("command", datagram.size(), packet.error());
      return;
    }
    switch (static_cast<natnet::MessageId>(packet->message_id)) {
      case natnet::MessageId::server_info: {
        natnet::Result<natnet::ServerInfo> decoded = natnet::decode_server_info(packet->payload);
        if (!decoded) {
          malformed("server info", datagram.size(), decoded.error());
        } else {
          info = std::move(decoded).value();
        }
        break;
      }
      case natnet::MessageId::response:
        if (!server_rate) server_rate = natnet::Response{packet->payload}.as_float();
        break;
      case natnet::MessageId::model_definitions: {
        if (!info) break;
        natnet::Result<natnet::ModelDefinitions> decoded =
            natnet::decode_model_definitions(packet->payload, info->natnet_version);
        if (!decoded) {
          malformed("model definitions", datagram.size(), decoded.error());
        } else {
          definitions = std::move(decoded).value();
          ++counters.definitions;
        }
        break;
      }
      default:
        break;
    }
  };

  // Sends `request` until `done()` or the timeout; false on timeout or interrupt.
  auto ask = [&](const std::vector<std::byte>& request, auto done) {
    const Clock::time_point deadline = Clock::now() + std::chrono::milliseconds(args.timeout_ms);
    Clock::time_point next_send = Clock::now();
    while (!done()) {
      if (interrupted() || Clock::now() >= deadline) return false;
      if (Clock::now() >= next_send) {
        command.send_to(request, server_command);
        next_send = Clock::now() + std::chrono::milliseconds(500);
      }
      pollfd p{command.fd(), POLLIN, 0};
      if (::poll(&p, 1, 50) > 0) {
        sockaddr_in from{};
        while (const std::optional<std::size_t> n = command.receive(buffer, from)) {
          take_reply(std::span<const std::byte>(buffer.data(), *n));
        }
      }
    }
    return true;
  };

  if (!ask(natnet::encode_connect(our_version), [&] { return info.has_value(); })) {
    std::fprintf(stderr, "%s: no NatNet server answered at %s:%d within %ld ms\n", me,
                 args.server.c_str(), args.command_port, args.timeout_ms);
    return 1;
  }
  const natnet::Version version = info->natnet_version;
  if (version.major > natnet::newest_known_major || version.major == 0) {
    std::fprintf(stderr,
                 "%s: %s %s speaks NatNet %s; this bridge decodes NatNet 2.x to %d.x only\n", me,
                 info->application.c_str(), natnet::to_string(info->application_version).c_str(),
                 natnet::to_string(version).c_str(), natnet::newest_known_major);
    return 1;
  }
  double rate_hz = args.rate_hz.value_or(0.0);
  if (!args.rate_hz) {
    if (!ask(natnet::encode_request(natnet::MessageId::request, "FrameRate"),
             [&] { return server_rate.has_value(); }) ||
        !(std::isfinite(*server_rate) && *server_rate > 0.0F)) {
      std::fprintf(stderr, "%s: the server did not state its frame rate: give --rate HZ\n", me);
      return 1;
    }
    rate_hz = *server_rate;
  }
  if (!ask(natnet::encode_request(natnet::MessageId::request_model_definitions),
           [&] { return definitions.has_value(); })) {
    std::fprintf(stderr, "%s: the server sent no model definitions within %ld ms\n", me,
                 args.timeout_ms);
    return 1;
  }

  // Data socket: the announced (or given) multicast group, else unicast.
  const bool multicast =
      group_override.has_value() || (!args.unicast && info->has_connection_info && info->multicast);
  const std::uint16_t data_port = static_cast<std::uint16_t>(
      args.data_port.value_or(info->data_port != 0 ? info->data_port : natnet::default_data_port));
  UdpSocket data;
  in_addr group{};
  if (multicast) {
    if (group_override) {
      group = *group_override;
    } else {
      std::memcpy(&group.s_addr, info->multicast_group.data(), 4);
    }
    in_addr any{};
    any.s_addr = htonl(INADDR_ANY);
    std::string e = data.bind(any, data_port, true);
    if (e.empty()) e = data.join(group, *local);
    if (!e.empty()) {
      char text[INET_ADDRSTRLEN];
      ::inet_ntop(AF_INET, &group, text, sizeof text);
      std::fprintf(stderr, "%s: cannot receive multicast %s:%u on %s: %s\n", me, text, data_port,
                   args.local.c_str(), e.c_str());
      return 1;
    }
  } else if (std::string e = data.bind(*local, args.data_port ? data_port : 0, true); !e.empty()) {
    std::fprintf(stderr, "%s: cannot open a data socket on %s: %s\n", me, args.local.c_str(),
                 e.c_str());
    return 1;
  }
  const std::vector<std::byte> keep_alive = natnet::encode_request(natnet::MessageId::keep_alive);
  if (!multicast) data.send_to(keep_alive, server_command);

  // Metadata from the current definitions; a new version whenever the labels change.
  natnet::LabelTable table(*definitions);
  protocol::MetadataMessage metadata;
  metadata.stream = args.stream;
  metadata.metadata_version = 1;
  metadata.rate_hz = rate_hz;
  metadata.source = "NatNet " + natnet::to_string(version) + " from " + info->application + " " +
                    natnet::to_string(info->application_version) + " at " + args.server;
  std::vector<std::byte> metadata_bytes;
  auto rebuild_metadata = [&]() {
    metadata.marker_names = table.labels();
    return protocol::encode(metadata, metadata_bytes).ok();
  };
  if (table.labels().empty()) {
    std::fprintf(stderr,
                 "%s: the server defines no labelled markers (no rigid body or skeleton with a "
                 "marker set)\n",
                 me);
    return 1;
  }
  if (!rebuild_metadata()) {
    std::fprintf(stderr, "%s: the model definitions do not make a valid stream description\n", me);
    return 1;
  }
  // The first Metadata waits for the daemon; later sends never block the capture.
  push.set(zmq::sockopt::sndtimeo, timeout_ms);
  auto send_metadata = [&]() {
    try {
      if (push.send(zmq::const_buffer(metadata_bytes.data(), metadata_bytes.size()),
                    zmq::send_flags::none)) {
        ++counters.metadata_sent;
        return true;
      }
    } catch (const zmq::error_t&) {
    }
    return false;
  };
  if (!send_metadata()) {
    std::fprintf(stderr, "%s: daemon at %s accepted no metadata for %ld ms\n", me,
                 args.endpoint.c_str(), args.timeout_ms);
    push.set(zmq::sockopt::linger, 0);
    return 1;
  }
  push.set(zmq::sockopt::sndtimeo, 0);
  if (!args.quiet) {
    std::fprintf(stderr,
                 "%s: %s %s (NatNet %s) at %s, %zu markers at %.6g Hz, %s data on port %u\n", me,
                 info->application.c_str(), natnet::to_string(info->application_version).c_str(),
                 natnet::to_string(version).c_str(), args.server.c_str(), table.labels().size(),
                 rate_hz, multicast ? "multicast" : "unicast", data_port);
  }

  natnet::CaptureClock capture_clock(info->high_resolution_clock_hz);
  natnet::FrameOfData frame;
  protocol::FrameMessage out;
  out.stream = args.stream;
  std::vector<std::byte> frame_bytes;
  std::optional<std::int32_t> last_frame_number;
  std::int64_t last_source_frame = 0;
  bool definitions_pending = false;
  Clock::time_point definitions_asked{};
  const auto metadata_period = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(args.metadata_period_s));
  Clock::time_point next_metadata = Clock::now() + metadata_period;
  StatusTicker status_ticker(args.status_period_s);
  Clock::time_point next_keep_alive = Clock::now() + std::chrono::seconds(1);
  const std::uint64_t definitions_before = counters.definitions;
  std::uint64_t definitions_seen = definitions_before;

  std::uint64_t run_sent = 0;  // frames of this run (sequence numbers restart with a run)
  // EndOfStream of the current run; false when the daemon did not take it in time.
  auto send_end = [&]() {
    protocol::EndOfStreamMessage end;
    end.stream = args.stream;
    end.frame_count = run_sent;
    end.last_source_frame = last_source_frame;
    std::vector<std::byte> end_bytes;
    if (!protocol::encode(end, end_bytes).ok()) return false;
    push.set(zmq::sockopt::sndtimeo, timeout_ms);
    bool sent = false;
    try {
      sent = push.send(zmq::const_buffer(end_bytes.data(), end_bytes.size()), zmq::send_flags::none)
                 .has_value();
    } catch (const zmq::error_t&) {
    }
    push.set(zmq::sockopt::sndtimeo, 0);
    return sent;
  };

  auto ask_definitions = [&]() {
    const Clock::time_point now = Clock::now();
    if (definitions_pending && now - definitions_asked < std::chrono::seconds(1)) return;
    command.send_to(natnet::encode_request(natnet::MessageId::request_model_definitions),
                    server_command);
    definitions_pending = true;
    definitions_asked = now;
  };

  auto take_frame = [&](std::span<const std::byte> payload, std::size_t datagram_bytes) {
    if (const auto r = natnet::decode_frame_into(payload, version, frame); !r) {
      malformed("frame", datagram_bytes, r.error());
      return;
    }
    ++counters.frames_in;
    if (last_frame_number && frame.frame_number == *last_frame_number) {
      ++counters.duplicates;
      return;
    }
    if (last_frame_number && frame.frame_number < *last_frame_number) {
      // A new take or a restarted server: the old run ends (the daemon flushes its smoother)
      // and a new one starts with new Metadata, so no frame of the old session is smoothed
      // together with the new one.
      ++counters.restarts;
      std::fprintf(stderr, "%s: frame numbers restarted (%d after %d): new session\n", me,
                   frame.frame_number, *last_frame_number);
      send_end();
      ++metadata.metadata_version;
      if (rebuild_metadata()) send_metadata();
      run_sent = 0;
    }
    last_frame_number = frame.frame_number;
    if (frame.tracked_models_changed()) ask_definitions();
    const natnet::FrameTally tally = natnet::to_protocol_frame(frame, table, policy, out);
    counters.unknown_markers += tally.unknown;
    counters.occluded += tally.occluded;
    counters.source_filled += tally.source_filled;
    if (tally.unknown > 0) ask_definitions();
    out.sequence = run_sent;
    out.source_frame = frame.frame_number;
    out.capture_time_ns = capture_clock.capture_time_ns(frame, unix_time_ns());
    out.metadata_version = metadata.metadata_version;
    if (!protocol::encode(out, frame_bytes).ok()) return;
    bool sent = false;
    try {
      sent = push.send(zmq::const_buffer(frame_bytes.data(), frame_bytes.size()),
                       zmq::send_flags::dontwait)
                 .has_value();
    } catch (const zmq::error_t&) {
    }
    if (sent) {
      ++counters.frames_sent;
      ++run_sent;
      last_source_frame = frame.frame_number;
    } else {
      ++counters.daemon_busy;
    }
  };

  auto take_datagram = [&](std::span<const std::byte> datagram) {
    natnet::Result<natnet::Packet> packet = natnet::split_packet(datagram);
    if (!packet) {
      malformed("data", datagram.size(), packet.error());
      return;
    }
    if (packet->message_id == static_cast<std::uint16_t>(natnet::MessageId::frame_of_data)) {
      take_frame(packet->payload, datagram.size());
    } else {
      take_reply(datagram);
    }
  };

  pollfd fds[2] = {{command.fd(), POLLIN, 0}, {data.fd(), POLLIN, 0}};
  while (!interrupted() &&
         !(args.max_frames && counters.frames_in >= static_cast<std::uint64_t>(*args.max_frames))) {
    const int ready = ::poll(fds, 2, 100);
    if (ready < 0 && errno != EINTR) {
      std::fprintf(stderr, "%s: poll: %s\n", me, std::strerror(errno));
      break;
    }
    for (int s = 0; s < 2 && ready > 0; ++s) {
      if ((fds[s].revents & POLLIN) == 0) continue;
      UdpSocket& socket = s == 0 ? command : data;
      sockaddr_in from{};
      while (const std::optional<std::size_t> n = socket.receive(buffer, from)) {
        take_datagram(std::span<const std::byte>(buffer.data(), *n));
        if (args.max_frames && counters.frames_in >= static_cast<std::uint64_t>(*args.max_frames)) {
          break;
        }
      }
    }
    if (counters.definitions != definitions_seen) {
      definitions_seen = counters.definitions;
      definitions_pending = false;
      natnet::LabelTable fresh(*definitions);
      if (fresh.labels() != table.labels() && !fresh.labels().empty()) {
        table = std::move(fresh);
        ++metadata.metadata_version;
        if (rebuild_metadata()) send_metadata();
        if (!args.quiet) {
          std::fprintf(stderr, "%s: tracked models changed: %zu markers (metadata version %u)\n",
                       me, table.labels().size(), metadata.metadata_version);
        }
      }
    }
    const Clock::time_point now = Clock::now();
    if (now >= next_metadata) {
      send_metadata();
      while (next_metadata <= now) next_metadata += metadata_period;
    }
    if (!multicast && now >= next_keep_alive) {
      data.send_to(keep_alive, server_command);
      next_keep_alive = now + std::chrono::seconds(1);
    }
    if (!args.quiet && status_ticker.due(now)) {
      print_status(counters, "");
    }
  }

  const bool end_sent = send_end();
  if (!args.quiet) print_status(counters, "end: ");
  if (!end_sent) {
    std::fprintf(stderr, "%s: daemon at %s accepted no end-of-stream for %ld ms\n", me,
                 args.endpoint.c_str(), args.timeout_ms);
    push.set(zmq::sockopt::linger, 0);
    return 1;
  }
  return 0;
}

}  // namespace markerfill::clients
