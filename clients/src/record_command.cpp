#include "record_command.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <set>
#include <vector>

#include <zmq.hpp>

#include "markerfill/formats/trial_io.hpp"
#include "markerfill/protocol/end_of_stream.hpp"
#include "markerfill/protocol/metadata.hpp"
#include "markerfill/protocol/topic.hpp"
#include "stream_support.hpp"

namespace markerfill::clients {

engine::SampleState sample_state_from_wire(protocol::MarkerState state, bool has_position) {
  using protocol::MarkerState;
  switch (state) {
    case MarkerState::observed:
      return engine::SampleState::observed;
    case MarkerState::filled_live:
    case MarkerState::filled_smoothed:
      return engine::SampleState::filled;
    case MarkerState::unfillable:
      return engine::SampleState::unfillable;
    case MarkerState::missing:
      return engine::SampleState::missing;
    case MarkerState::input_rejected:
      return has_position ? engine::SampleState::filled : engine::SampleState::missing;
    case MarkerState::unset:
      break;
  }
  return has_position ? engine::SampleState::observed : engine::SampleState::missing;
}

CLI::App* add_record_command(CLI::App& app, RecordArgs& args) {
  CLI::App* record = app.add_subcommand(
      "record", "Record one stream published by markerfilld to a C3D/TRC/CSV file.");
  record->add_option("--from", args.endpoint, "The daemon's output endpoint")->required();
  record->add_option("--stream", args.stream, "Stream to record")->required();
  record->add_option("--out", args.output, "Output recording (.c3d, .trc, .csv)")->required();
  record->add_option("--topic", args.topic, "live (causal filter) or smoothed (fixed-lag)")
      ->capture_default_str()
      ->check(CLI::IsMember({"live", "smoothed"}));
  record->add_option("--frames", args.frames, "Stop after this many frames (default: at end-of-stream)")
      ->check(CLI::PositiveNumber);
  record->add_option("--timeout-ms", args.timeout_ms,
                     "Fail when no message of the stream arrives for this long")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  record->add_flag("-q,--quiet", args.quiet, "No summary line");
  add_curve_options(*record, args.curve);
  return record;
}

namespace {

struct Counters {
  long decode_errors = 0;
  long frames_lost = 0;          // gaps in the daemon's sequence numbers
  long frames_other_markers = 0; // frames whose marker set differs from the recording's
};

// The trial of the kept frames, all following `metadata` (same marker names).
formats::Trial build_trial(const std::vector<protocol::FrameMessage>& frames,
                           const protocol::MetadataMessage& metadata) {
  formats::Trial trial;
  trial.labels = metadata.marker_names;
  trial.rate_hz = metadata.rate_hz;
  trial.units = std::string(protocol::wire_length_unit);
  trial.first_frame = frames.empty() ? 1 : frames.front().source_frame;
  const std::ptrdiff_t rows = static_cast<std::ptrdiff_t>(frames.size());
  const std::ptrdiff_t markers = trial.marker_count();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  trial.positions.resize(rows, 3 * markers);
  trial.sd.setConstant(rows, markers, nan);
  trial.states.resize(static_cast<std::size_t>(rows * markers));
  for (std::ptrdiff_t f = 0; f < rows; ++f) {
    const protocol::FrameMessage& frame = frames[static_cast<std::size_t>(f)];
    for (std::ptrdiff_t m = 0; m < markers; ++m) {
      const std::size_t i = static_cast<std::size_t>(m);
      bool finite = true;
      for (int axis = 0; axis < 3; ++axis) {
        const double value = frame.positions_mm[3 * i + static_cast<std::size_t>(axis)];
        trial.positions(f, 3 * m + axis) = value;
        finite = finite && std::isfinite(value);
      }
      trial.states[static_cast<std::size_t>(f * markers + m)] =
          sample_state_from_wire(frame.states[i], finite);
      if (frame.has_sd()) trial.sd(f, m) = static_cast<double>(frame.sd_mm[i]);
    }
  }
  return trial;
}

}  // namespace

int run_record_command(const RecordArgs& args) {
  const char* const me = "markerfill record";
  if (!protocol::is_valid_stream_name(args.stream)) {
    std::fprintf(stderr, "%s: stream name '%s' is not 1..64 characters of [A-Za-z0-9_.-]\n", me,
                 args.stream.c_str());
    return 2;
  }
  if (!formats::format_from_extension(args.output)) {
    std::fprintf(stderr, "%s: %s: unknown output format (use .c3d, .trc or .csv)\n", me,
                 args.output.c_str());
    return 2;
  }
  const std::optional<protocol::TopicKind> wanted = protocol::parse_topic_kind(args.topic);
  if (!wanted || (*wanted != protocol::TopicKind::live &&
                  *wanted != protocol::TopicKind::smoothed)) {
    std::fprintf(stderr, "%s: --topic must be live or smoothed\n", me);
    return 2;
  }

  install_interrupt_handlers();
  zmq::context_t context(1);
  zmq::socket_t socket(context, zmq::socket_type::sub);
  socket.set(zmq::sockopt::rcvtimeo, receive_slice_ms);
  socket.set(zmq::sockopt::linger, 0);
  // The daemon may publish faster than we write; do not drop on a slow disk.
  socket.set(zmq::sockopt::rcvhwm, 0);
  if (const std::optional<std::string> error = apply_curve_client(socket, args.curve)) {
    std::fprintf(stderr, "%s: %s\n", me, error->c_str());
    return 2;
  }
  try {
    socket.connect(args.endpoint);
  } catch (const zmq::error_t& e) {
    std::fprintf(stderr, "%s: cannot connect to '%s': %s\n", me, args.endpoint.c_str(), e.what());
    return 2;
  }
  socket.set(zmq::sockopt::subscribe, protocol::stream_subscription_prefix(args.stream));

  using Clock = std::chrono::steady_clock;
  const auto timeout = std::chrono::milliseconds(args.timeout_ms);
  std::map<std::uint32_t, protocol::MetadataMessage> metadata;  // by metadata_version
  std::vector<protocol::FrameMessage> frames;
  std::optional<protocol::MetadataMessage> latest_metadata;
  Counters counters;
  std::optional<std::uint64_t> next_sequence;
  std::optional<std::uint64_t> session;
  bool ended = false;
  bool timed_out = false;
  bool stopped = false;
  PublishedMessage message;
  protocol::FrameMessage frame;

  std::set<std::uint32_t> versions_seen;  // metadata versions the kept frames refer to
  auto have_all_metadata = [&]() {
    for (std::uint32_t version : versions_seen) {
      if (metadata.find(version) == metadata.end()) return false;
    }
    return true;
  };
  auto done_receiving = [&]() {
    return ended || (args.frames && static_cast<long>(frames.size()) >= *args.frames);
  };

  while (!(done_receiving() && have_all_metadata())) {
    const ReceiveOutcome outcome = receive_published(socket, Clock::now() + timeout, message);
    if (outcome == ReceiveOutcome::timed_out) {
      timed_out = true;
      break;
    }
    if (outcome == ReceiveOutcome::interrupted) {
      stopped = true;
      break;
    }
    if (outcome == ReceiveOutcome::malformed) {
      ++counters.decode_errors;
      continue;
    }
    const std::span<const std::byte> bytes(message.payload);
    const protocol::DecodeResult<protocol::MessageHeader> header = protocol::peek_header(bytes);
    if (!header || !protocol::topic_matches(message.topic, *header) ||
        header->stream != args.stream) {
      ++counters.decode_errors;
      continue;
    }
    switch (header->type) {
      case protocol::MessageType::frame: {
        if (done_receiving()) break;  // only waiting for metadata now
        if (!protocol::decode_frame_into(bytes, frame)) {
          ++counters.decode_errors;
          break;
        }
        if (frame.smoothed != (*wanted == protocol::TopicKind::smoothed)) break;
        if (session != frame.session_id) next_sequence.reset();  // a new daemon run
        session = frame.session_id;
        if (next_sequence && frame.sequence > *next_sequence) {
          counters.frames_lost += static_cast<long>(frame.sequence - *next_sequence);
        }
        next_sequence = frame.sequence + 1;
        versions_seen.insert(frame.metadata_version);
        frames.push_back(frame);
        break;
      }
      case protocol::MessageType::metadata: {
        protocol::DecodeResult<protocol::MetadataMessage> decoded =
            protocol::decode_metadata(bytes);
        if (!decoded) {
          ++counters.decode_errors;
          break;
        }
        latest_metadata = decoded.value();
        metadata[decoded->metadata_version] = std::move(decoded).value();
        break;
      }
      case protocol::MessageType::end_of_stream: {
        if (!protocol::decode_end_of_stream(bytes)) {
          ++counters.decode_errors;
          break;
        }
        ended = true;
        break;
      }
      default:
        break;  // status: only keeps the timeout from firing
    }
  }

  if (frames.empty()) {
    if (timed_out) {
      std::fprintf(stderr, "%s: no frames of stream '%s' on %s/%s within %ld ms\n", me,
                   args.stream.c_str(), args.endpoint.c_str(), args.topic.c_str(),
                   args.timeout_ms);
      return 1;
    }
    if (stopped) {
      std::fprintf(stderr, "%s: interrupted before any frame arrived\n", me);
      return 1;
    }
  }
  // Labels come from the metadata of the first frame; frames that follow another marker set
  // cannot go into the same file.
  const protocol::MetadataMessage* layout = nullptr;
  if (!frames.empty()) {
    auto found = metadata.find(frames.front().metadata_version);
    if (found != metadata.end()) layout = &found->second;
  } else if (latest_metadata) {
    layout = &*latest_metadata;
  }
  if (layout == nullptr) {
    std::fprintf(stderr, "%s: no metadata for stream '%s' arrived within %ld ms; cannot label %zu "
                 "frames\n", me, args.stream.c_str(), args.timeout_ms, frames.size());
    return 1;
  }
  std::vector<protocol::FrameMessage> kept;
  kept.reserve(frames.size());
  for (protocol::FrameMessage& f : frames) {
    auto found = metadata.find(f.metadata_version);
    const bool same_layout = found != metadata.end() &&
                             found->second.marker_names == layout->marker_names &&
                             f.marker_count() == layout->marker_names.size();
    if (same_layout) {
      kept.push_back(std::move(f));
    } else {
      ++counters.frames_other_markers;
    }
  }

  formats::Trial trial = build_trial(kept, *layout);
  formats::Result<void> written = formats::write_trial(args.output, trial);
  if (!written) {
    std::fprintf(stderr, "%s: %s\n", me, written.error().message.c_str());
    return 1;
  }
  if (!args.quiet) {
    long filled = 0;
    for (engine::SampleState s : trial.states) filled += s == engine::SampleState::filled;
    const protocol::MetadataMessage& model = latest_metadata ? *latest_metadata : *layout;
    std::fprintf(stderr,
                 "markerfill record: %zu frames of %s/%s to %s, %ld samples filled, model "
                 "version %u (%s), %ld lost, %ld decode errors%s%s\n",
                 kept.size(), args.stream.c_str(), args.topic.c_str(), args.output.c_str(), filled,
                 model.model_version, protocol::to_string(model.model_state),
                 counters.frames_lost, counters.decode_errors,
                 counters.frames_other_markers > 0
                     ? (", " + std::to_string(counters.frames_other_markers) +
                        " frames with another marker set dropped").c_str()
                     : "",
                 ended ? ", end of stream" : (timed_out || stopped ? ", incomplete" : ""));
  }
  if (timed_out) {
    std::fprintf(stderr, "%s: no message of stream '%s' for %ld ms before the end of stream; "
                 "wrote the %zu frames received\n", me, args.stream.c_str(), args.timeout_ms,
                 kept.size());
    return 1;
  }
  return 0;
}

}  // namespace markerfill::clients
