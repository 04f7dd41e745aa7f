#include "replay_command.hpp"

#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <optional>
#include <thread>
#include <variant>
#include <vector>
#include <zmq.hpp>

#include "daemon_watch.hpp"
#include "markerfill/app/occlusion.hpp"
#include "markerfill/app/trial_units.hpp"
#include "markerfill/formats/trial_io.hpp"
#include "markerfill/protocol/end_of_stream.hpp"
#include "markerfill/protocol/frame.hpp"
#include "markerfill/protocol/metadata.hpp"
#include "progress.hpp"
#include "redis_streams.hpp"
#include "stream_support.hpp"

namespace markerfill::clients {

namespace {

// Frames queued in ZeroMQ before a send blocks (never drops: PUSH blocks at the mark). Enough
// to absorb a scheduling hiccup in the daemon, small enough that the daemon stays near "now".
constexpr int send_high_water_mark = 1000;

// Frames per second to pace at; 0 = as fast as the daemon accepts them.
struct Pacing {
  double rate_hz = 0.0;
  std::string text;
};

std::optional<Pacing> parse_rate(const std::string& text, double file_rate_hz,
                                 std::string& problem) {
  if (text == "max") return Pacing{0.0, "max"};
  if (text == "realtime") {
    if (!(file_rate_hz > 0.0 && std::isfinite(file_rate_hz))) {
      problem = "the recording states no frame rate: give --rate HZ or --rate max";
      return std::nullopt;
    }
    return Pacing{file_rate_hz, "realtime"};
  }
  double hz = 0.0;
  const char* const end = text.data() + text.size();
  const std::from_chars_result parsed = std::from_chars(text.data(), end, hz);
  if (text.empty() || parsed.ec != std::errc{} || parsed.ptr != end || !std::isfinite(hz) ||
      hz <= 0.0) {
    problem = "--rate must be realtime, max or a positive rate in Hz, not '" + text + "'";
    return std::nullopt;
  }
  return Pacing{hz, text + " Hz"};
}

class Sender {
 public:
  Sender(zmq::socket_t& socket, long timeout_ms) : socket_(socket), timeout_ms_(timeout_ms) {}

  // False when the daemon took nothing for the whole timeout, or on interrupt.
  bool send(const std::vector<std::byte>& bytes) {
    while (true) {
      try {
        const zmq::send_result_t sent =
            socket_.send(zmq::const_buffer(bytes.data(), bytes.size()), zmq::send_flags::none);
        return sent.has_value();
      } catch (const zmq::error_t& e) {
        if (e.num() != EINTR || interrupted()) return false;
      }
    }
  }

  [[nodiscard]] long timeout_ms() const { return timeout_ms_; }

 private:
  zmq::socket_t& socket_;
  long timeout_ms_;
};

// What a frame rejection reason means for the producer, as a " (…)" suffix.
const char* describe_frame_rejection(const std::string& reason) {
  if (reason == "stream_ended") {
    return " (the stream had ended, e.g. another producer sent its EndOfStream or it was idle "
           "past stream_release_ms: a new run starts with Metadata)";
  }
  if (reason == "not_stream_owner") return " (another peer owns the stream)";
  if (reason == "unknown_stream") return " (the daemon has no metadata of the stream)";
  return "";
}

}  // namespace

CLI::App* add_replay_command(CLI::App& app, ReplayArgs& args) {
  CLI::App* replay = app.add_subcommand(
      "replay", "Stream a C3D/TRC/CSV recording frame by frame to markerfilld (ZeroMQ PUSH).");
  replay->add_option("input", args.input, "Recording to replay (.c3d, .trc, .csv)")->required();
  replay
      ->add_option("--to", args.endpoint,
                   "The daemon's input endpoint, e.g. tcp://127.0.0.1:5555, or a fleet's Redis, "
                   "redis://HOST:PORT")
      ->required();
  replay->add_option("--stream", args.stream, "Stream name (default: the file name stem)");
  replay
      ->add_option("--rate", args.rate,
                   "realtime (the file's rate, steady-clock deadlines), max (as fast as the "
                   "daemon accepts, never dropping) or a rate in Hz")
      ->capture_default_str();
  replay->add_flag("--loop", args.loop,
                   "Repeat the recording until interrupted (sequence numbers continue, source "
                   "frame numbers restart)");
  replay
      ->add_option("--passes", args.passes,
                   "Passes over the file (default 1; with --loop: no limit)")
      ->check(CLI::PositiveNumber);
  replay->add_option("--occlude", args.occlude,
                     "Artificial gaps: marker:start:length (marker label or 0-based index, frames "
                     "0-based) or random:N:LEN[:SEED], comma-separated");
  replay->add_option("--units", args.units,
                     "Length unit of inputs that do not state one (CSV): mm, cm or m (default mm)");
  replay
      ->add_option("--metadata-period", args.metadata_period_s,
                   "Seconds between repeated Metadata messages")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  replay
      ->add_option("--timeout-ms", args.timeout_ms,
                   "Give up when the daemon accepts nothing for this long")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  replay->add_flag("-q,--quiet", args.quiet, "No occlusion report or summary line");
  replay->add_option("--status-from", args.status_from,
                     "The daemon's output endpoint, watched for a rejection of the stream (exit "
                     "1) and its end-of-stream (default: --to's tcp port + 1; exit 1 when no "
                     "daemon status comes from it; none = send unchecked)");
  add_curve_options(*replay, args.curve);
  return replay;
}

int run_replay_command(const ReplayArgs& args) {
  const char* const me = "markerfill replay";
  const std::string stream = args.stream.empty() ? stream_name_from_path(args.input) : args.stream;
  if (!protocol::is_valid_stream_name(stream)) {
    std::fprintf(stderr, "%s: stream name '%s' is not 1..64 characters of [A-Za-z0-9_.-]\n", me,
                 stream.c_str());
    return 2;
  }
  if (args.passes && *args.passes < 1) {
    std::fprintf(stderr, "%s: --passes must be >= 1\n", me);
    return 2;
  }

  formats::ReadOptions read_options;
  read_options.fallback_units = args.units;
  formats::Result<formats::Trial> read = formats::read_trial(args.input, read_options);
  if (!read) {
    std::fprintf(stderr, "%s: %s\n", me, read.error().message.c_str());
    return 1;
  }
  formats::Trial trial = std::move(read).value();
  formats::Result<app::UnitScale> scale = app::unit_scale(trial, args.input);
  if (!scale) {
    std::fprintf(stderr, "%s: %s\n", me, scale.error().message.c_str());
    return 1;
  }
  if (scale->assumed && !args.quiet) {
    std::fprintf(stderr, "%s: %s states no length unit; assuming mm (use --units)\n", me,
                 args.input.c_str());
  }

  std::string problem;
  const std::optional<Pacing> pacing = parse_rate(args.rate, trial.rate_hz, problem);
  if (!pacing) {
    std::fprintf(stderr, "%s: %s\n", me, problem.c_str());
    return 2;
  }
  const double nominal_rate_hz = trial.rate_hz > 0.0 ? trial.rate_hz : pacing->rate_hz;
  if (!(nominal_rate_hz > 0.0 && std::isfinite(nominal_rate_hz))) {
    std::fprintf(stderr, "%s: the recording states no frame rate: give --rate HZ\n", me);
    return 2;
  }

  app::OcclusionParse occlusion =
      app::parse_occlusion_spec(args.occlude, trial.labels, trial.frame_count());
  if (const std::string* bad = std::get_if<std::string>(&occlusion)) {
    std::fprintf(stderr, "%s: %s\n", me, bad->c_str());
    return 2;
  }
  const std::vector<app::OcclusionGap>& gaps = std::get<std::vector<app::OcclusionGap>>(occlusion);

  // Protocol v1 carries millimetres only.
  engine::FrameMatrix positions_mm = trial.positions * scale->mm_per_unit;
  app::apply_occlusion(positions_mm, gaps);
  if (!args.quiet) {
    for (const app::OcclusionGap& gap : gaps) {
      std::fprintf(stderr, "%s: occluded %s\n", me, app::describe_gap(gap, trial.labels).c_str());
    }
  }

  protocol::MetadataMessage metadata;
  metadata.stream = stream;
  metadata.metadata_version = 1;
  metadata.marker_names = trial.labels;
  metadata.rate_hz = nominal_rate_hz;
  metadata.source = "markerfill replay " + std::filesystem::path(args.input).filename().string();
  if (!trial.source_format.empty()) metadata.source += " (" + trial.source_format + ")";
  if (scale->units != "mm") metadata.source += ", converted from " + scale->units + " to mm";
  std::vector<std::byte> metadata_bytes;
  if (protocol::EncodeStatus status = protocol::encode(metadata, metadata_bytes); !status) {
    std::fprintf(stderr, "%s: %s: cannot send its metadata (%s)\n", me, args.input.c_str(),
                 protocol::to_string(status.error()));
    return 1;
  }

  if (redis::is_redis_url(args.endpoint)) {
    return replay_to_redis({.url = args.endpoint,
                            .stream = stream,
                            .metadata = metadata,
                            .positions_mm = std::move(positions_mm),
                            .first_frame = trial.first_frame,
                            .rate_hz = pacing->rate_hz,
                            .pacing_text = pacing->text,
                            .passes = args.passes.value_or(args.loop ? 0L : 1L),
                            .metadata_period_s = args.metadata_period_s,
                            .timeout_ms = args.timeout_ms,
                            .max_len = 0,
                            .quiet = args.quiet});
  }
  install_interrupt_handlers();
  zmq::context_t context(1);
  const int timeout_ms = static_cast<int>(std::min<long>(args.timeout_ms, 1L << 30));
  // A send timeout means the daemon is not there or has stopped reading; queued frames and the
  // EndOfStream get the same time to leave after close.
  Expected<zmq::socket_t, Error> pusher =
      open_pusher(context, args.endpoint, args.curve, send_high_water_mark, timeout_ms, timeout_ms);
  if (!pusher) {
    std::fprintf(stderr, "%s: %s\n", me, pusher.error().message.c_str());
    return 2;
  }
  zmq::socket_t& socket = *pusher;
  // Watching the daemon's output tells us when it refuses the stream (rate_too_high, …).
  const bool watch_explicit = !args.status_from.empty() && args.status_from != "none";
  const std::string watch_endpoint =
      args.status_from == "none"
          ? std::string()
          : (watch_explicit ? args.status_from : default_output_endpoint(args.endpoint));
  DaemonWatch watch(context, watch_endpoint, stream, args.endpoint, args.curve);
  if (watch.setup_error()) {
    std::fprintf(stderr, "%s: %s\n", me, watch.setup_error()->c_str());
    return 2;
  }
  // Unwatched, a stream the daemon refused would end in exit 0: only "none" sends unchecked.
  if (args.status_from != "none") {
    const bool watching =
        !watch_endpoint.empty() &&
        watch.wait_connected(std::chrono::milliseconds(watch_explicit ? timeout_ms : 1000));
    if (!watching) {
      std::fprintf(stderr,
                   "%s: no daemon status from %s, so whether the daemon accepts stream '%s' "
                   "cannot be checked; give --status-from with the daemon's output endpoint "
                   "(or none to send unchecked)%s\n",
                   me,
                   watch_endpoint.empty() ? "the endpoint next to --to" : watch_endpoint.c_str(),
                   stream.c_str(), curve_silence_hint(args.curve).c_str());
      return 1;
    }
  }
  // Frames sent of all passes (a count without end with --loop); drawn only on a terminal.
  std::optional<Progress> progress;
  auto rejected = [&]() {
    if (progress) progress->finish();
    if (const std::optional<DaemonWatch::FrameRejection>& frames = watch.frame_rejection()) {
      // Input is PULL: the daemon tells on <stream>/status what it did with our frames.
      std::fprintf(stderr,
                   "%s: the daemon rejected %llu %s%s of stream '%s' from %s: %s%s; stopped\n", me,
                   static_cast<unsigned long long>(frames->count),
                   frames->message_type == "end_of_stream" ? "end-of-stream" : "frame",
                   frames->count == 1 ? "" : "s", stream.c_str(),
                   frames->peer.empty() ? "us" : frames->peer.c_str(), watch.rejection()->c_str(),
                   describe_frame_rejection(*watch.rejection()));
    } else {
      std::fprintf(stderr, "%s: the daemon rejected stream '%s': %s\n", me, stream.c_str(),
                   watch.rejection()->c_str());
    }
    socket.set(zmq::sockopt::linger, 0);
    return 1;
  };
  Sender sender(socket, args.timeout_ms);
  auto unreachable = [&](const char* what) {
    if (progress) progress->finish();
    if (interrupted()) {
      std::fprintf(stderr, "%s: interrupted while sending %s\n", me, what);
    } else {
      std::fprintf(stderr, "%s: daemon at %s accepted no %s for %ld ms%s\n", me,
                   args.endpoint.c_str(), what, args.timeout_ms,
                   curve_silence_hint(args.curve).c_str());
    }
    socket.set(zmq::sockopt::linger, 0);
    return 1;
  };

  using Clock = std::chrono::steady_clock;
  const Clock::time_point start = Clock::now();
  const auto metadata_period = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(args.metadata_period_s));
  watch.note_metadata(metadata);
  if (!sender.send(metadata_bytes)) return unreachable("metadata");
  Clock::time_point next_metadata = start + metadata_period;
  long metadata_sent = 1;

  const std::ptrdiff_t frame_count = trial.frame_count();
  const std::ptrdiff_t marker_count = trial.marker_count();
  // 0 = until interrupted.
  const long max_passes = args.passes.value_or(args.loop ? 0L : 1L);
  protocol::FrameMessage frame;
  frame.stream = stream;
  frame.metadata_version = metadata.metadata_version;
  frame.positions_mm.resize(static_cast<std::size_t>(3 * marker_count));
  frame.states.resize(static_cast<std::size_t>(marker_count));
  std::vector<std::byte> frame_bytes;
  std::uint64_t sent = 0;
  std::int64_t last_source_frame = 0;
  std::uint64_t restarts_seen = 0;
  std::vector<std::uint64_t> restart_noticed_at;  // frames sent when each restart was seen
  long passes_done = 0;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (!args.quiet) progress.emplace("markerfill replay", max_passes * frame_count, "frames");

  while (!interrupted() && (max_passes == 0 || passes_done < max_passes) && frame_count > 0) {
    for (std::ptrdiff_t t = 0; t < frame_count && !interrupted(); ++t) {
      if (pacing->rate_hz > 0.0) {
        // Absolute deadlines from one start time: late frames do not push later ones back.
        const auto due = std::chrono::duration_cast<Clock::duration>(
            std::chrono::duration<double>(static_cast<double>(sent) / pacing->rate_hz));
        std::this_thread::sleep_until(start + due);
      }
      const Clock::time_point now = Clock::now();
      if (now >= next_metadata) {
        if (!sender.send(metadata_bytes)) return unreachable("metadata");
        ++metadata_sent;
        while (next_metadata <= now) next_metadata += metadata_period;
      }
      for (std::ptrdiff_t m = 0; m < marker_count; ++m) {
        const bool observed = engine::marker_observed(positions_mm, t, m);
        frame.states[static_cast<std::size_t>(m)] =
            observed ? protocol::MarkerState::observed : protocol::MarkerState::missing;
        for (int axis = 0; axis < 3; ++axis) {
          frame.positions_mm[static_cast<std::size_t>(3 * m + axis)] =
              observed ? positions_mm(t, 3 * m + axis) : nan;
        }
      }
      frame.sequence = sent;
      frame.source_frame = trial.first_frame + t;
      frame.capture_time_ns = unix_time_ns();
      if (protocol::EncodeStatus status = protocol::encode(frame, frame_bytes); !status) {
        if (progress) progress->finish();
        std::fprintf(stderr, "%s: cannot encode frame %lld: %s\n", me,
                     static_cast<long long>(frame.source_frame),
                     protocol::to_string(status.error()));
        socket.set(zmq::sockopt::linger, 0);
        return 1;
      }
      if (watch.connected()) watch.note_sent(frame.sequence, frame.capture_time_ns);
      if (!sender.send(frame_bytes)) return unreachable("frame");
      ++sent;
      if (progress) progress->update(static_cast<std::int64_t>(sent));
      if (watch.connected() && sent % 32 == 1) {
        watch.poll();
        if (watch.rejection()) return rejected();
        if (watch.take_metadata_request()) {
          // The daemon has lost our Metadata: tell it again, or every frame is refused.
          if (!sender.send(metadata_bytes)) return unreachable("metadata");
          ++metadata_sent;
        }
        if (watch.session_changes() > restarts_seen) {
          // The new daemon knows nothing of the stream: tell it at once, not at the period.
          restarts_seen = watch.session_changes();
          restart_noticed_at.push_back(sent);
          if (progress) {
            char line[256];
            std::snprintf(line, sizeof line,
                          "%s: the daemon restarted (session %016llx) while frame %llu was "
                          "sent; metadata sent again",
                          me, static_cast<unsigned long long>(watch.session().value_or(0)),
                          static_cast<unsigned long long>(sent));
            progress->print_line(line);
          }
          if (!sender.send(metadata_bytes)) return unreachable("metadata");
          ++metadata_sent;
        }
      }
      last_source_frame = frame.source_frame;
    }
    ++passes_done;
  }

  if (progress) progress->finish();
  protocol::EndOfStreamMessage end;
  end.stream = stream;
  end.frame_count = sent;
  end.last_source_frame = last_source_frame;
  std::vector<std::byte> end_bytes;
  if (protocol::EncodeStatus status = protocol::encode(end, end_bytes); !status) {
    std::fprintf(stderr, "%s: cannot encode end-of-stream: %s\n", me,
                 protocol::to_string(status.error()));
    return 1;
  }
  // An interrupt ends the stream cleanly: the daemon still gets its EndOfStream.
  const bool was_interrupted = interrupted();
  watch.note_end_sent();
  if (!sender.send(end_bytes) && !was_interrupted) return unreachable("end-of-stream");
  if (watch.connected()) {
    watch.wait_for_end(std::chrono::milliseconds(args.timeout_ms));
    if (watch.rejection()) return rejected();
    if (!watch.end_seen() && !was_interrupted) {
      std::fprintf(stderr, "%s: the daemon published no end-of-stream for '%s' within %ld ms\n", me,
                   stream.c_str(), args.timeout_ms);
      return 1;
    }
  }

  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
  if (!args.quiet) {
    std::fprintf(stderr,
                 "markerfill replay: %llu frames (%ld pass%s) of stream '%s' to %s at %s, "
                 "%ld metadata, %zu gaps occluded, %.3f s (%.0f frames/s)%s\n",
                 static_cast<unsigned long long>(sent), passes_done, passes_done == 1 ? "" : "es",
                 stream.c_str(), args.endpoint.c_str(), pacing->text.c_str(), metadata_sent,
                 gaps.size(), seconds, seconds > 0.0 ? static_cast<double>(sent) / seconds : 0.0,
                 was_interrupted ? ", interrupted" : "");
  }
  watch.poll();
  std::string refused;
  if (const std::optional<DaemonWatch::FrameRejection>& unknown =
          watch.unknown_stream_rejection()) {
    refused = "; it rejected " + std::to_string(unknown->count) + " " +
              (unknown->message_type == "end_of_stream" ? "end-of-stream" : "frame") +
              (unknown->count == 1 ? "" : "s") + " as unknown_stream" +
              describe_frame_rejection("unknown_stream") + ", metadata sent again";
  }
  if (watch.session_changes() > 0) {
    // Frames the lost session had (its window, its queue, its model) were never published.
    std::string noticed;
    for (std::uint64_t at : restart_noticed_at) {
      noticed += (noticed.empty() ? " after frame " : ", ") + std::to_string(at);
    }
    std::fprintf(stderr,
                 "%s: the daemon at %s restarted %llu time%s during the replay of '%s' (session "
                 "%016llx -> %016llx%s): frames it had of the lost session were never "
                 "published%s\n",
                 me, args.endpoint.c_str(),
                 static_cast<unsigned long long>(watch.session_changes()),
                 watch.session_changes() == 1 ? "" : "s", stream.c_str(),
                 static_cast<unsigned long long>(watch.first_session().value_or(0)),
                 static_cast<unsigned long long>(watch.session().value_or(0)), noticed.c_str(),
                 refused.c_str());
    return 3;
  }
  if (!refused.empty()) {
    std::fprintf(stderr, "%s: frames of '%s' were lost at %s%s\n", me, stream.c_str(),
                 args.endpoint.c_str(), refused.c_str());
    return 1;
  }
  return 0;
}

}  // namespace markerfill::clients
