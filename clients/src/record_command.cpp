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
#include "markerfill/protocol/dispatch.hpp"
#include "markerfill/protocol/end_of_stream.hpp"
#include "markerfill/protocol/metadata.hpp"
#include "markerfill/protocol/status.hpp"
#include "markerfill/protocol/topic.hpp"
#include "redis_streams.hpp"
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
    case MarkerState::source_filled:
      // Not a measurement: the capture system estimated it.
      return has_position ? engine::SampleState::filled : engine::SampleState::missing;
    case MarkerState::unset:
      break;
  }
  return has_position ? engine::SampleState::observed : engine::SampleState::missing;
}

CLI::App* add_record_command(CLI::App& app, RecordArgs& args) {
  CLI::App* record = app.add_subcommand(
      "record", "Record one stream published by markerfilld to a C3D/TRC/CSV file.");
  record
      ->add_option("--from", args.endpoint,
                   "The daemon's output endpoint, or a fleet's Redis, redis://HOST:PORT")
      ->required();
  record->add_option("--stream", args.stream, "Stream to record")->required();
  record->add_option("--out", args.output, "Output recording (.c3d, .trc, .csv)")->required();
  record->add_option("--topic", args.topic, "live (causal filter) or smoothed (fixed-lag)")
      ->capture_default_str()
      ->check(CLI::IsMember({"live", "smoothed"}));
  record
      ->add_option("--frames", args.frames,
                   "Stop after this many frames (default: at end-of-stream)")
      ->check(CLI::PositiveNumber);
  record
      ->add_option("--timeout-ms", args.timeout_ms,
                   "Fail when no frame of the topic arrives for this long (status and "
                   "metadata do not count)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  record->add_flag("--allow-loss", args.allow_loss,
                   "Exit 0 even when frames were lost on the way (default: exit 3)");
  record->add_option("--schedule-out", args.schedule_out,
                     "Write the model schedule (which model version served which frames) from "
                     "the daemon's status as JSON, for fill --lag --model-schedule");
  record->add_flag("-q,--quiet", args.quiet, "No summary line");
  add_curve_options(*record, args.curve);
  return record;
}

namespace {

struct Counters {
  long decode_errors = 0;
  long frames_other_markers = 0;  // frames whose marker set differs from the recording's
};

// What record keeps of the messages of one stream and topic.
class RecordHandler final : public protocol::MessageHandler {
 public:
  RecordHandler(const RecordArgs& args, protocol::TopicKind wanted)
      : args_(args), smoothed_(wanted == protocol::TopicKind::smoothed) {}

  void set_topic(const std::string& topic) { topic_ = &topic; }

  bool wants(const protocol::MessageHeader& header) override {
    if (!protocol::topic_matches(*topic_, header) || header.stream != args_.stream) {
      ++counters.decode_errors;
      return false;
    }
    return true;
  }
  void on_malformed(const protocol::MessageHeader* /*header*/, protocol::DecodeError) override {
    ++counters.decode_errors;
  }
  void on_frame(const protocol::MessageHeader& /*header*/, protocol::FrameMessage& frame) override {
    if (done_receiving()) return;  // only waiting for metadata now
    if (frame.smoothed != smoothed_) return;
    session = frame.session_id;
    sequence.observe(frame.session_id, frame.sequence, frame.source_frame);
    if (frame.capture_time_ns != 0) latency.record(unix_time_ns() - frame.capture_time_ns);
    versions_seen.insert(frame.metadata_version);
    frames.push_back(frame);
  }
  void on_metadata(const protocol::MessageHeader& /*header*/,
                   protocol::MetadataMessage& decoded) override {
    latest_metadata = decoded;
    metadata[decoded.metadata_version] = std::move(decoded);
  }
  void on_end_of_stream(const protocol::MessageHeader& /*header*/,
                        protocol::EndOfStreamMessage& /*eos*/) override {
    ended = true;
  }
  // The daemon repeats where a stream ended in its status: the end of stream is known even
  // when the EndOfStream message itself was lost, and so are lost frames at the very end.
  void on_status(const protocol::MessageHeader& /*header*/,
                 protocol::StatusMessage& status) override {
    if (!frames.empty() && status.session_id == session) remember_schedule(status.details);
    if (frames.empty() || status.session_id != session || done_receiving()) return;
    const nlohmann::json* last = nullptr;
    if (auto it = status.details.find("end_of_stream");
        it != status.details.end() && it->is_object()) {
      if (auto l = it->find("last_sequence"); l != it->end() && l->is_number_unsigned()) {
        last = &*l;
      }
    }
    if (last == nullptr) return;
    const auto last_sequence = last->get<std::uint64_t>();
    if (last_sequence + 1 < sequence.next().value_or(0)) return;  // an earlier stream's end
    sequence.missing_through(last_sequence);
    ended = true;
    ended_by_status = true;
  }

  // Statuses carry the newest spans of the schedule; the union over all of them is the whole.
  void remember_schedule(const nlohmann::json& details) {
    if (auto late = details.find("late_swaps"); late != details.end() && late->is_number()) {
      late_swaps = late->get<std::int64_t>();
    }
    const auto model = details.find("model");
    if (model == details.end() || !model->is_object()) return;
    const auto spans = model->find("schedule");
    if (spans == model->end() || !spans->is_array()) return;
    for (const nlohmann::json& span : *spans) {
      if (span.is_object() && span.contains("version") && span["version"].is_number_unsigned()) {
        schedule[span["version"].get<std::uint32_t>()] = span;
      }
    }
  }

  [[nodiscard]] bool done_receiving() const {
    return ended || (args_.frames && static_cast<long>(frames.size()) >= *args_.frames);
  }
  [[nodiscard]] bool have_all_metadata() const {
    for (std::uint32_t version : versions_seen) {
      if (metadata.find(version) == metadata.end()) return false;
    }
    return true;
  }

  std::map<std::uint32_t, protocol::MetadataMessage> metadata;  // by metadata_version
  std::vector<protocol::FrameMessage> frames;
  std::optional<protocol::MetadataMessage> latest_metadata;
  std::set<std::uint32_t> versions_seen;  // metadata versions the kept frames refer to
  Counters counters;
  SequenceTracker sequence;
  protocol::LatencyHistogram latency;  // capture → receipt here
  std::optional<std::uint64_t> session;
  bool ended = false;
  bool ended_by_status = false;
  std::map<std::uint32_t, nlohmann::json> schedule;  // model version → span
  std::int64_t late_swaps = 0;

 private:
  const RecordArgs& args_;
  bool smoothed_;
  const std::string* topic_ = nullptr;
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
  trial.predictors.assign(static_cast<std::size_t>(rows * markers), 0);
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
      trial.predictors[static_cast<std::size_t>(f * markers + m)] = frame.predictor(i);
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
  if (!wanted ||
      (*wanted != protocol::TopicKind::live && *wanted != protocol::TopicKind::smoothed)) {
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
  if (const auto error = apply_curve_client(socket, args.curve); !error) {
    std::fprintf(stderr, "%s: %s\n", me, error.error().message.c_str());
    return 2;
  }
  // redis://HOST:PORT: the fleet's output streams instead of a daemon's XPUB.
  std::optional<RedisSubscription> redis;
  if (redis::is_redis_url(args.endpoint)) {
    Expected<RedisSubscription, Error> opened =
        RedisSubscription::open(args.endpoint, args.stream, *wanted);
    if (!opened) {
      std::fprintf(stderr, "%s: %s\n", me, opened.error().message.c_str());
      return 1;
    }
    redis.emplace(std::move(opened).value());
  } else {
    try {
      socket.connect(args.endpoint);
    } catch (const zmq::error_t& e) {
      std::fprintf(stderr, "%s: cannot connect to '%s': %s\n", me, args.endpoint.c_str(), e.what());
      return 2;
    }
    socket.set(zmq::sockopt::subscribe, protocol::stream_subscription_prefix(args.stream));
  }

  using Clock = std::chrono::steady_clock;
  const auto timeout = std::chrono::milliseconds(args.timeout_ms);
  RecordHandler handler(args, *wanted);
  bool timed_out = false;
  bool stopped = false;
  PublishedMessage message;
  protocol::FrameMessage frame;
  // Only frames (and the end of the stream) are progress: the daemon's periodic status and
  // metadata keep arriving from a stream that has stopped delivering.
  Clock::time_point last_progress = Clock::now();

  while (!(handler.done_receiving() && handler.have_all_metadata())) {
    const ReceiveOutcome outcome =
        redis ? redis->receive(last_progress + timeout, message)
              : receive_published(socket, last_progress + timeout, message);
    if (outcome == ReceiveOutcome::timed_out) {
      timed_out = true;
      break;
    }
    if (outcome == ReceiveOutcome::interrupted) {
      stopped = true;
      break;
    }
    if (outcome == ReceiveOutcome::malformed) {
      ++handler.counters.decode_errors;
      continue;
    }
    const std::size_t frames_before = handler.frames.size();
    const bool ended_before = handler.ended;
    handler.set_topic(message.topic);
    protocol::dispatch(message.payload, handler, frame);
    if (handler.frames.size() != frames_before || handler.ended != ended_before) {
      last_progress = Clock::now();
    }
  }
  std::vector<protocol::FrameMessage>& frames = handler.frames;
  const std::map<std::uint32_t, protocol::MetadataMessage>& metadata = handler.metadata;
  const std::optional<protocol::MetadataMessage>& latest_metadata = handler.latest_metadata;
  Counters& counters = handler.counters;
  const bool ended = handler.ended;

  if (frames.empty()) {
    if (timed_out) {
      std::fprintf(stderr, "%s: no frames of stream '%s' on %s/%s within %ld ms\n", me,
                   args.stream.c_str(), args.endpoint.c_str(), args.topic.c_str(), args.timeout_ms);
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
    std::fprintf(stderr,
                 "%s: no metadata for stream '%s' arrived within %ld ms; cannot label %zu "
                 "frames\n",
                 me, args.stream.c_str(), args.timeout_ms, frames.size());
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
  if (!args.schedule_out.empty()) {
    nlohmann::json spans = nlohmann::json::array();
    for (const auto& [version, span] : handler.schedule) spans.push_back(span);
    const nlohmann::json out = {{"late_swaps", handler.late_swaps}, {"schedule", spans}};
    std::FILE* file = std::fopen(args.schedule_out.c_str(), "w");
    if (file == nullptr || std::fputs((out.dump(1) + "\n").c_str(), file) < 0) {
      if (file != nullptr) std::fclose(file);
      std::fprintf(stderr, "%s: cannot write %s\n", me, args.schedule_out.c_str());
      return 1;
    }
    std::fclose(file);
  }
  const std::string sessions = describe_session_changes(handler.sequence.session_changes());
  if (!args.quiet) {
    long filled = 0;
    for (engine::SampleState s : trial.states) filled += s == engine::SampleState::filled;
    const protocol::MetadataMessage& model = latest_metadata ? *latest_metadata : *layout;
    std::fprintf(stderr,
                 "markerfill record: %zu frames of %s/%s to %s, %ld samples filled, model "
                 "version %u (%s), %llu lost, %ld decode errors%s%s%s%s; latency capture "
                 "to receipt %s\n",
                 kept.size(), args.stream.c_str(), args.topic.c_str(), args.output.c_str(), filled,
                 model.model_version, protocol::to_string(model.model_state),
                 static_cast<unsigned long long>(handler.sequence.lost()), counters.decode_errors,
                 counters.frames_other_markers > 0
                     ? (", " + std::to_string(counters.frames_other_markers) +
                        " frames with another marker set dropped")
                           .c_str()
                     : "",
                 ended ? ", end of stream" : (timed_out || stopped ? ", incomplete" : ""),
                 handler.ended_by_status ? " (from the daemon status)" : "",
                 sessions.empty() ? "" : (", " + sessions).c_str(),
                 describe_latency(handler.latency).c_str());
  }
  if (timed_out) {
    std::fprintf(stderr,
                 "%s: no frame of %s/%s for %ld ms before the end of stream; "
                 "wrote the %zu frames received\n",
                 me, args.stream.c_str(), args.topic.c_str(), args.timeout_ms, kept.size());
    return 1;
  }
  if (!sessions.empty() && !args.allow_loss) {
    // The model restarted with the daemon: the file holds two sessions' output.
    std::fprintf(stderr,
                 "%s: the daemon restarted during the recording: %s; %llu frames of %s/%s lost "
                 "in all; the file has the %zu received (--allow-loss accepts this)\n",
                 me, sessions.c_str(), static_cast<unsigned long long>(handler.sequence.lost()),
                 args.stream.c_str(), args.topic.c_str(), kept.size());
    return 3;
  }
  if (handler.sequence.lost() > 0 && !args.allow_loss) {
    std::fprintf(stderr,
                 "%s: %llu frames of %s/%s were lost on the way (gaps in the daemon's "
                 "sequence numbers); the file has the %zu received (--allow-loss accepts this)\n",
                 me, static_cast<unsigned long long>(handler.sequence.lost()), args.stream.c_str(),
                 args.topic.c_str(), kept.size());
    return 3;
  }
  return 0;
}

}  // namespace markerfill::clients
