#include "bridge_qtm_command.hpp"

#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <thread>
#include <vector>
#include <zmq.hpp>

#include "markerfill/bridges/qtm_protocol.hpp"
#include "markerfill/bridges/source_clock.hpp"
#include "markerfill/protocol/codec.hpp"
#include "markerfill/protocol/end_of_stream.hpp"
#include "markerfill/protocol/frame.hpp"
#include "markerfill/protocol/metadata.hpp"

namespace markerfill::clients {

namespace {

namespace qtm = bridges::qtm;
const char* const me = "markerfill bridge qtm";
using Clock = std::chrono::steady_clock;

// Packets from QTM: data packets of many markers, XML of many labels.
constexpr std::uint32_t max_server_packet_bytes = 64U << 20;

enum class Got { packet, timeout, closed, malformed };

// A blocking TCP connection to a QTM RT server, read packet by packet with timeouts.
class QtmConnection {
 public:
  QtmConnection() = default;
  ~QtmConnection() { close(); }
  QtmConnection(const QtmConnection&) = delete;
  QtmConnection& operator=(const QtmConnection&) = delete;

  bool open(const std::string& host, int port, int timeout_ms, std::string& error) {
    close();
    addrinfo hints{};
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_STREAM;
    addrinfo* found = nullptr;
    const std::string service = std::to_string(port);
    if (const int rc = getaddrinfo(host.c_str(), service.c_str(), &hints, &found); rc != 0) {
      error = gai_strerror(rc);
      return false;
    }
    error = "no address";
    for (addrinfo* a = found; a != nullptr && fd_ < 0; a = a->ai_next) {
      const int fd = socket(a->ai_family, a->ai_socktype | SOCK_NONBLOCK, a->ai_protocol);
      if (fd < 0) continue;
      int rc = ::connect(fd, a->ai_addr, a->ai_addrlen);
      if (rc != 0 && errno == EINPROGRESS) {
        pollfd p{fd, POLLOUT, 0};
        rc = poll(&p, 1, timeout_ms) == 1 ? 0 : -1;
        int so_error = rc == 0 ? 0 : ETIMEDOUT;
        socklen_t length = sizeof so_error;
        if (rc == 0) getsockopt(fd, SOL_SOCKET, SO_ERROR, &so_error, &length);
        if (so_error != 0) {
          errno = so_error;
          rc = -1;
        }
      }
      if (rc != 0) {
        error = std::strerror(errno);
        ::close(fd);
        continue;
      }
      const int one = 1;
      setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
      fd_ = fd;
    }
    freeaddrinfo(found);
    used_ = 0;
    return fd_ >= 0;
  }

  void close() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
    used_ = 0;
  }

  bool send_command(std::string_view text) {
    std::vector<std::byte> packet;
    qtm::encode_text_packet(qtm::PacketType::command, text, packet);
    std::size_t sent = 0;
    while (sent < packet.size()) {
      pollfd p{fd_, POLLOUT, 0};
      if (poll(&p, 1, 1000) != 1) return false;
      const ssize_t n = ::send(fd_, packet.data() + sent, packet.size() - sent, MSG_NOSIGNAL);
      if (n <= 0) return false;
      sent += static_cast<std::size_t>(n);
    }
    return true;
  }

  // The next whole packet (its bytes in `out`, header included) within `timeout_ms`.
  Got next(int timeout_ms, std::vector<std::byte>& out, qtm::DecodeError& error) {
    const Clock::time_point deadline = Clock::now() + std::chrono::milliseconds(timeout_ms);
    while (true) {
      const qtm::Result<std::optional<qtm::Packet>> packet = qtm::next_packet(
          std::span<const std::byte>(buffer_.data(), used_), max_server_packet_bytes);
      if (!packet) {
        error = packet.error();
        return Got::malformed;
      }
      if (packet->has_value()) {
        const std::size_t size = (*packet)->size_bytes;
        out.assign(buffer_.begin(), buffer_.begin() + static_cast<std::ptrdiff_t>(size));
        std::memmove(buffer_.data(), buffer_.data() + size, used_ - size);
        used_ -= size;
        return Got::packet;
      }
      if (used_ >= qtm::header_bytes) {
        std::uint32_t size = 0;
        std::memcpy(&size, buffer_.data(), 4);
        if (buffer_.size() < size) buffer_.resize(size);
      } else if (buffer_.size() < 64 * 1024) {
        buffer_.resize(64 * 1024);
      }
      const auto left =
          std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
      if (left.count() <= 0) return Got::timeout;
      pollfd p{fd_, POLLIN, 0};
      const int ready = poll(&p, 1, static_cast<int>(left.count()));
      if (ready == 0) return Got::timeout;
      if (ready < 0) {
        if (errno == EINTR) return Got::timeout;
        return Got::closed;
      }
      const ssize_t n = ::recv(fd_, buffer_.data() + used_, buffer_.size() - used_, 0);
      if (n == 0) return Got::closed;
      if (n < 0) {
        if (errno == EINTR || errno == EAGAIN) continue;
        return Got::closed;
      }
      used_ += static_cast<std::size_t>(n);
    }
  }

 private:
  int fd_ = -1;
  std::vector<std::byte> buffer_;
  std::size_t used_ = 0;
};

std::optional<qtm::Packet> view(const std::vector<std::byte>& bytes) {
  const qtm::Result<std::optional<qtm::Packet>> p =
      qtm::next_packet(bytes, max_server_packet_bytes);
  if (!p || !p->has_value()) return std::nullopt;
  return **p;
}

std::string text_of(const qtm::Packet& packet) {
  const qtm::Result<std::string> text = qtm::packet_text(packet);
  return text ? *text : std::string("(unreadable text)");
}

struct Counters {
  std::uint64_t connects = 0;
  std::uint64_t connection_losses = 0;
  std::uint64_t frames_in = 0;
  std::uint64_t frames_sent = 0;
  std::uint64_t not_taken = 0;  // the daemon did not take the frame at once
  std::uint64_t malformed = 0;
  std::uint64_t count_mismatch = 0;  // a frame whose marker count is not the labels'
  std::uint64_t events = 0;
  std::uint64_t parameters = 0;
  std::uint64_t metadata_sent = 0;
  std::uint64_t runs_ended = 0;
};

}  // namespace

CLI::App* add_bridge_qtm_command(CLI::App& bridge, BridgeQtmArgs& args) {
  CLI::App* cmd = bridge.add_subcommand(
      "qtm", "Stream 3D markers from Qualisys Track Manager (QTM RT protocol) to markerfilld.");
  cmd->footer(
      "Example (QTM on 192.168.0.20 with real-time output enabled):\n"
      "  markerfill bridge qtm --host 192.168.0.20 --to tcp://127.0.0.1:5555 --stream qtm\n"
      "Labels and frequency come from QTM's 3D and General parameters; NaN positions are\n"
      "missing. A capture start or stop, or changed labels, start a new run (EndOfStream, new\n"
      "Metadata). Lost connections are retried with back-off (0.25 s doubling to\n"
      "--max-backoff).");
  cmd->add_option("--host", args.host, "QTM's address")->required();
  cmd->add_option("--port", args.port,
                  "QTM's base port; the bridge connects to the little-endian port, base + 1")
      ->capture_default_str()
      ->check(CLI::Range(0, 65534));
  cmd->add_option("--to", args.endpoint, "The daemon's input endpoint, e.g. tcp://127.0.0.1:5555")
      ->required();
  cmd->add_option("--stream", args.stream, "Stream name")->required()->check(stream_name_check());
  cmd->add_option("--component", args.component, "3D component to stream")
      ->capture_default_str()
      ->check(CLI::IsMember({"3d", "3dres"}));
  cmd->add_option("--rate", args.rate_hz, "Frame rate (Hz); default: QTM's capture frequency")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--metadata-period", args.metadata_period_s, "Seconds between Metadata re-sends")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--status-period", args.status_period_s,
                  "Seconds between status lines on stderr (0 = at exit only)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--timeout-ms", args.timeout_ms,
                  "Wait this long for each answer from QTM and for the daemon's first receive")
      ->capture_default_str()
      ->check(CLI::Range(1L, 3600000L));
  cmd->add_option("--max-backoff", args.max_backoff_s, "Longest wait between reconnects (s)")
      ->capture_default_str()
      ->check(CLI::Range(0.25, 600.0));
  cmd->add_option("--frames", args.max_frames, "Stop after this many frames")
      ->check(CLI::PositiveNumber);
  cmd->add_flag("-q,--quiet", args.quiet, "No status lines (faults are still reported)");
  add_curve_options(*cmd, args.curve);
  return cmd;
}

int run_bridge_qtm_command(const BridgeQtmArgs& args) {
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

  Counters counters;
  auto status = [&](const char* when) {
    auto n = [](std::uint64_t v) { return static_cast<unsigned long long>(v); };
    std::fprintf(stderr,
                 "%s: %s%llu connections (%llu lost), %llu frames in, %llu sent, %llu not taken "
                 "by the daemon, %llu malformed, %llu with the wrong marker count, %llu events, "
                 "%llu parameters, %llu metadata, %llu runs ended\n",
                 me, when, n(counters.connects), n(counters.connection_losses),
                 n(counters.frames_in), n(counters.frames_sent), n(counters.not_taken),
                 n(counters.malformed), n(counters.count_mismatch), n(counters.events),
                 n(counters.parameters), n(counters.metadata_sent), n(counters.runs_ended));
  };

  protocol::MetadataMessage metadata;
  metadata.stream = args.stream;
  metadata.source = "QTM RT at " + args.host + ":" + std::to_string(args.port + 1);
  bool have_metadata = false;       // labels known
  bool metadata_announced = false;  // the current version was sent (this run)
  bool first_metadata = true;
  std::uint64_t run_sent = 0;
  std::int64_t last_source_frame = 0;
  bridges::SourceClock capture_clock;  // QTM's frame timestamps (µs) as our capture times

  auto send_bytes = [&](const std::vector<std::byte>& bytes, bool wait) {
    push.set(zmq::sockopt::sndtimeo, wait ? timeout_ms : 0);
    try {
      return push
          .send(zmq::const_buffer(bytes.data(), bytes.size()),
                wait ? zmq::send_flags::none : zmq::send_flags::dontwait)
          .has_value();
    } catch (const zmq::error_t&) {
      return false;
    }
  };
  // Returns false when the daemon never took the first Metadata (a fatal configuration error).
  auto send_metadata = [&]() {
    std::vector<std::byte> bytes;
    if (!protocol::encode(metadata, bytes).ok()) return true;
    const bool sent = send_bytes(bytes, true);
    if (sent) {
      ++counters.metadata_sent;
      metadata_announced = true;
    }
    if (!sent && first_metadata) return false;
    first_metadata = false;
    return true;
  };
  auto end_run = [&]() {
    if (run_sent == 0) return;
    protocol::EndOfStreamMessage end;
    end.stream = args.stream;
    end.frame_count = run_sent;
    end.last_source_frame = last_source_frame;
    std::vector<std::byte> bytes;
    if (protocol::encode(end, bytes).ok()) send_bytes(bytes, true);
    ++counters.runs_ended;
    run_sent = 0;
    metadata_announced = false;
    ++metadata.metadata_version;  // the next run is announced afresh
  };
  // New parameters: a change of labels or rate ends the run and makes a new Metadata version.
  auto apply_parameters = [&](const qtm::Parameters& p) {
    ++counters.parameters;
    const double rate = args.rate_hz ? *args.rate_hz : p.frequency_hz;
    if (p.labels.empty() || !(rate > 0.0)) {
      std::fprintf(stderr, "%s: QTM reports %zu labelled trajectories at %.6g Hz: waiting\n", me,
                   p.labels.size(), rate);
      have_metadata = false;
      return;
    }
    if (have_metadata && p.labels == metadata.marker_names && rate == metadata.rate_hz) return;
    end_run();
    if (have_metadata) ++metadata.metadata_version;
    if (metadata.metadata_version == 0) metadata.metadata_version = 1;
    metadata.marker_names = p.labels;
    metadata.rate_hz = rate;
    have_metadata = true;
    metadata_announced = false;
    if (!args.quiet) {
      std::fprintf(stderr, "%s: %zu labels at %.6g Hz (metadata version %u)\n", me, p.labels.size(),
                   rate, metadata.metadata_version);
    }
  };

  const std::string stream_command =
      "StreamFrames AllFrames " + std::string(args.component == "3dres" ? "3DRes" : "3D");
  const auto metadata_period = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(args.metadata_period_s));
  StatusTicker status_ticker(args.status_period_s);
  double backoff_s = 0.25;
  bool reported_down = false;
  bool done = false;
  int exit_code = 0;
  QtmConnection qtm_rt;
  std::vector<std::byte> bytes;
  protocol::FrameMessage out;
  out.stream = args.stream;
  std::vector<std::byte> frame_bytes;

  auto wait_backoff = [&]() {
    const Clock::time_point until = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                                       std::chrono::duration<double>(backoff_s));
    while (!interrupted() && Clock::now() < until) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    backoff_s = std::min(2.0 * backoff_s, args.max_backoff_s);
  };

  // Waits for a packet of `type` (events in between are handled by the caller's loop later:
  // during the handshake they are only counted).
  auto await = [&](qtm::PacketType type, std::string& failure) -> std::optional<qtm::Packet> {
    const Clock::time_point deadline = Clock::now() + std::chrono::milliseconds(timeout_ms);
    while (Clock::now() < deadline && !interrupted()) {
      qtm::DecodeError error{};
      const Got got = qtm_rt.next(receive_slice_ms, bytes, error);
      if (got == Got::timeout) continue;
      if (got == Got::closed) {
        failure = "QTM closed the connection";
        return std::nullopt;
      }
      if (got == Got::malformed) {
        ++counters.malformed;
        failure = std::string("malformed packet: ") + qtm::to_string(error);
        return std::nullopt;
      }
      const std::optional<qtm::Packet> packet = view(bytes);
      if (!packet) continue;
      if (packet->type == type) return packet;
      if (packet->type == qtm::PacketType::error) {
        failure = "QTM refused: " + text_of(*packet);
        return std::nullopt;
      }
      if (packet->type == qtm::PacketType::event) ++counters.events;
    }
    failure = "no answer from QTM within " + std::to_string(timeout_ms) + " ms";
    return std::nullopt;
  };

  while (!done && !interrupted()) {
    std::string failure;
    if (!qtm_rt.open(args.host, args.port + 1, timeout_ms, failure)) {
      if (!reported_down) {
        std::fprintf(stderr, "%s: cannot connect to QTM at %s:%d: %s (retrying)\n", me,
                     args.host.c_str(), args.port + 1, failure.c_str());
        reported_down = true;
      }
      wait_backoff();
      continue;
    }
    bool ok = false;
    if (const auto welcome = await(qtm::PacketType::command, failure)) {
      const std::string version_command = "Version 1.25";
      if (qtm_rt.send_command(version_command)) {
        if (const auto reply = await(qtm::PacketType::command, failure)) {
          if (text_of(*reply) != "Version set to 1.25") {
            failure = "QTM answered '" + text_of(*reply) + "' to " + version_command;
          } else if (qtm_rt.send_command("GetParameters General 3D")) {
            if (const auto xml = await(qtm::PacketType::xml, failure)) {
              const std::optional<qtm::Parameters> p = qtm::parse_parameters_xml(text_of(*xml));
              if (!p) {
                failure = "QTM's 3D parameters are unreadable";
              } else {
                apply_parameters(*p);
                ok = qtm_rt.send_command(stream_command);
                if (!ok) failure = "cannot send StreamFrames";
              }
            }
          }
        }
      }
    }
    if (!ok) {
      std::fprintf(stderr, "%s: QTM at %s:%d: %s (retrying)\n", me, args.host.c_str(),
                   args.port + 1, failure.c_str());
      qtm_rt.close();
      wait_backoff();
      continue;
    }
    ++counters.connects;
    if (!args.quiet) {
      std::fprintf(stderr, "%s: connected to QTM at %s:%d, streaming %s\n", me, args.host.c_str(),
                   args.port + 1, args.component.c_str());
    }
    reported_down = false;
    backoff_s = 0.25;
    Clock::time_point next_metadata = Clock::now();
    Clock::time_point parameters_asked = Clock::now() - std::chrono::seconds(2);
    auto ask_parameters = [&]() {
      if (Clock::now() - parameters_asked < std::chrono::seconds(1)) return;
      parameters_asked = Clock::now();
      qtm_rt.send_command("GetParameters General 3D");
    };

    while (!interrupted()) {
      const Clock::time_point now = Clock::now();
      if (!args.quiet && status_ticker.due(now)) {
        status("");
      }
      // A run is announced with its first frame; afterwards Metadata is repeated periodically.
      if (have_metadata && metadata_announced && now >= next_metadata) {
        send_metadata();
        next_metadata = now + metadata_period;
      }
      qtm::DecodeError error{};
      const Got got = qtm_rt.next(receive_slice_ms, bytes, error);
      if (got == Got::timeout) continue;
      if (got != Got::packet) {
        ++counters.connection_losses;
        if (got == Got::malformed) ++counters.malformed;
        std::fprintf(
            stderr, "%s: %s (reconnecting)\n", me,
            got == Got::closed
                ? "QTM closed the connection"
                : (std::string("malformed packet from QTM: ") + qtm::to_string(error)).c_str());
        break;
      }
      const std::optional<qtm::Packet> packet = view(bytes);
      if (!packet) continue;
      if (packet->type == qtm::PacketType::data) {
        ++counters.frames_in;
        const qtm::Result<qtm::DecodedFrame> frame = qtm::decode_data(*packet);
        if (!frame || !(frame->has_3d || frame->has_residual)) {
          if (++counters.malformed <= 10) {
            std::fprintf(stderr, "%s: dropped a malformed data packet (%zu bytes): %s\n", me,
                         packet->size_bytes,
                         frame ? "no 3D component" : qtm::to_string(frame.error()));
          }
          continue;
        }
        const std::size_t markers = frame->xyz_mm.size() / 3;
        if (!have_metadata || markers != metadata.marker_names.size()) {
          ++counters.count_mismatch;
          ask_parameters();  // the labels changed under us
          continue;
        }
        if (!metadata_announced) {
          if (!send_metadata()) {
            std::fprintf(stderr, "%s: daemon at %s accepted no metadata for %d ms\n", me,
                         args.endpoint.c_str(), timeout_ms);
            push.set(zmq::sockopt::linger, 0);
            return 1;
          }
          next_metadata = Clock::now() + metadata_period;
          if (!metadata_announced) continue;
        }
        out.sequence = run_sent;
        out.source_frame = frame->frame_number;
        const std::int64_t received_ns = unix_time_ns();
        out.capture_time_ns =
            frame->timestamp_us < (std::uint64_t{1} << 53)
                ? capture_clock.capture_time_ns(
                      static_cast<std::int64_t>(frame->timestamp_us) * 1000,
                      static_cast<std::int64_t>(frame->timestamp_us) * 1000, received_ns)
                : received_ns;
        out.metadata_version = metadata.metadata_version;
        out.positions_mm.resize(3 * markers);
        out.states.resize(markers);
        for (std::size_t k = 0; k < markers; ++k) {
          bool seen = true;
          for (std::size_t a = 0; a < 3; ++a) {
            const float v = frame->xyz_mm[3 * k + a];
            out.positions_mm[3 * k + a] = v;
            seen = seen && std::isfinite(v);
          }
          out.states[k] = seen ? protocol::MarkerState::observed : protocol::MarkerState::missing;
          if (!seen) {
            for (std::size_t a = 0; a < 3; ++a) out.positions_mm[3 * k + a] = std::nan("");
          }
        }
        if (!protocol::encode(out, frame_bytes).ok()) continue;
        if (send_bytes(frame_bytes, false)) {
          ++counters.frames_sent;
          ++run_sent;
          last_source_frame = out.source_frame;
        } else {
          ++counters.not_taken;
        }
        if (args.max_frames &&
            counters.frames_sent >= static_cast<std::uint64_t>(*args.max_frames)) {
          done = true;
          break;
        }
      } else if (packet->type == qtm::PacketType::event) {
        ++counters.events;
        const qtm::Result<qtm::Event> event = qtm::decode_event(*packet);
        if (!event) continue;
        switch (*event) {
          case qtm::Event::capture_started:
          case qtm::Event::rt_from_file_started:
          case qtm::Event::camera_settings_changed:
            ask_parameters();
            break;
          case qtm::Event::capture_stopped:
          case qtm::Event::rt_from_file_stopped:
            end_run();
            break;
          default:
            break;
        }
      } else if (packet->type == qtm::PacketType::xml) {
        const std::optional<qtm::Parameters> p = qtm::parse_parameters_xml(text_of(*packet));
        if (p) {
          apply_parameters(*p);
        } else if (++counters.malformed <= 10) {
          std::fprintf(stderr, "%s: QTM's 3D parameters are unreadable\n", me);
        }
      } else if (packet->type == qtm::PacketType::error) {
        std::fprintf(stderr, "%s: QTM: %s\n", me, text_of(*packet).c_str());
      }
    }
    end_run();
    qtm_rt.close();
    if (!done && !interrupted()) wait_backoff();
  }
  if (!args.quiet) status("end: ");
  return exit_code;
}

}  // namespace markerfill::clients
