#include "record_command.hpp"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <deque>
#include <filesystem>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <span>
#include <utility>
#include <vector>
#include <zmq.hpp>

#include "markerfill/formats/csv.hpp"
#include "markerfill/formats/trial_io.hpp"
#include "markerfill/formats/trial_writer.hpp"
#include "markerfill/protocol/dispatch.hpp"
#include "markerfill/protocol/end_of_stream.hpp"
#include "markerfill/protocol/metadata.hpp"
#include "markerfill/protocol/status.hpp"
#include "markerfill/protocol/topic.hpp"
#include "progress.hpp"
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
  record->add_option("--stream", args.stream, "Stream to record")
      ->required()
      ->check(stream_name_check());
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
  using VersionKey = std::pair<std::uint64_t, std::uint32_t>;  // session, metadata version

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
    if (received == 0) {
      // A session's sequences start at 0, a new run of an ended stream at the next_sequence
      // its status named: what lies before our first frame was published before we joined.
      const std::uint64_t expected =
          run_start && run_start->first == frame.session_id ? run_start->second : 0;
      joined_late = frame.sequence > expected ? frame.sequence - expected : 0;
    }
    session = frame.session_id;
    sequence.observe(frame.session_id, frame.sequence, frame.source_frame);
    if (frame.capture_time_ns != 0) latency.record(unix_time_ns() - frame.capture_time_ns);
    versions_seen.insert({frame.session_id, frame.metadata_version});
    pending.push_back(frame);
    ++received;
  }
  void on_metadata(const protocol::MessageHeader& /*header*/,
                   protocol::MetadataMessage& decoded) override {
    latest_metadata = decoded;
    const VersionKey key{decoded.session_id, decoded.metadata_version};
    metadata[key] = std::move(decoded);
  }
  void on_end_of_stream(const protocol::MessageHeader& /*header*/,
                        protocol::EndOfStreamMessage& /*eos*/) override {
    ended = true;
  }
  // The daemon repeats where a stream ended in its status: the end of stream is known even
  // when the EndOfStream message itself was lost, and so are lost frames at the very end.
  void on_status(const protocol::MessageHeader& /*header*/,
                 protocol::StatusMessage& status) override {
    if (received == 0) note_run_start(status);
    if (received > 0 && status.session_id == session) remember_schedule(status.details);
    if (received == 0 || status.session_id != session || done_receiving()) return;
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

  // A status of an ended stream before our first frame: its next run starts at next_sequence.
  void note_run_start(const protocol::StatusMessage& status) {
    const nlohmann::json& details = status.details;
    if (!details.is_object() || !details.contains("end_of_stream")) return;
    const auto next = details.find("next_sequence");
    if (next == details.end() || !next->is_number_unsigned()) return;
    run_start = {status.session_id, next->get<std::uint64_t>()};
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
    return ended || (args_.frames && received >= *args_.frames);
  }
  [[nodiscard]] bool have_all_metadata() const {
    for (const VersionKey& key : versions_seen) {
      if (metadata_of(key.first, key.second) == nullptr) return false;
    }
    return true;
  }

  // The metadata a frame's markers follow. A version whose own metadata was lost (the daemon
  // republishes only its newest) is known from a later one of the same marker set: the daemon
  // numbers the models of one marker set base, base + 1, …, and metadata version V with model
  // version M says V - M .. V are all that marker set's.
  [[nodiscard]] const protocol::MetadataMessage* metadata_of(std::uint64_t session_id,
                                                             std::uint32_t version) const {
    // The first known version from `version` on: if its marker set starts after `version`,
    // so do those of every later one.
    const auto it = metadata.lower_bound({session_id, version});
    if (it == metadata.end() || it->first.first != session_id) return nullptr;
    const protocol::MetadataMessage& m = it->second;
    if (m.metadata_version == version) return &m;
    const bool same_set =
        m.model_version <= m.metadata_version && m.metadata_version - m.model_version <= version;
    return same_set ? &m : nullptr;
  }

  std::map<VersionKey, protocol::MetadataMessage> metadata;
  // Frames received and not yet written (their metadata has not arrived): the recording
  // itself is on disk, not here.
  std::deque<protocol::FrameMessage> pending;
  long received = 0;
  std::optional<protocol::MetadataMessage> latest_metadata;
  std::set<VersionKey> versions_seen;  // metadata versions the kept frames refer to
  Counters counters;
  SequenceTracker sequence;
  protocol::LatencyHistogram latency;  // capture → receipt here
  std::optional<std::uint64_t> session;
  bool ended = false;
  bool ended_by_status = false;
  // Frames of the session (of the stream's current run when its start was seen) published
  // before the first one received: a late join, not a loss.
  std::uint64_t joined_late = 0;
  std::optional<std::pair<std::uint64_t, std::uint64_t>> run_start;  // session, first sequence
  std::map<std::uint32_t, nlohmann::json> schedule;                  // model version → span
  std::int64_t late_swaps = 0;

 private:
  const RecordArgs& args_;
  bool smoothed_;
  const std::string* topic_ = nullptr;
};

std::string describe_late_join(std::uint64_t frames) {
  return "joined late: " + std::to_string(frames) + " frame" + (frames == 1 ? "" : "s") +
         " of this session " + (frames == 1 ? "was" : "were") +
         " published before the first one recorded";
}

// The trial of the kept frames, all following `metadata` (same marker names); its frames are
// numbered from `first_frame`.
formats::Trial build_trial(std::span<const protocol::FrameMessage* const> frames,
                           const protocol::MetadataMessage& metadata, std::int64_t first_frame) {
  formats::Trial trial;
  trial.labels = metadata.marker_names;
  trial.rate_hz = metadata.rate_hz;
  trial.units = std::string(protocol::wire_length_unit);
  trial.first_frame = first_frame;
  const std::ptrdiff_t rows = static_cast<std::ptrdiff_t>(frames.size());
  const std::ptrdiff_t markers = trial.marker_count();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  trial.positions.resize(rows, 3 * markers);
  trial.sd.setConstant(rows, markers, nan);
  trial.states.resize(static_cast<std::size_t>(rows * markers));
  trial.predictors.assign(static_cast<std::size_t>(rows * markers), 0);
  for (std::ptrdiff_t f = 0; f < rows; ++f) {
    const protocol::FrameMessage& frame = *frames[static_cast<std::size_t>(f)];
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

struct FileCloser {
  void operator()(std::FILE* file) const { std::fclose(file); }
};

}  // namespace

int run_record_command(const RecordArgs& args) {
  const char* const me = "markerfill record";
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

  // The output is created (and takes a byte) before anything is recorded: a mistyped path, an
  // unwritable directory or a full disk must not cost a take.
  formats::Result<formats::TrialWriter> created = formats::TrialWriter::create(args.output);
  if (!created) {
    std::fprintf(stderr, "%s: %s\n", me, created.error().message.c_str());
    return 1;
  }
  formats::TrialWriter writer = std::move(created).value();
  std::unique_ptr<std::FILE, FileCloser> schedule_file;
  if (!args.schedule_out.empty()) {
    errno = 0;
    schedule_file.reset(std::fopen(args.schedule_out.c_str(), "w"));
    if (!schedule_file) {
      std::fprintf(stderr, "%s: cannot write %s: %s\n", me, args.schedule_out.c_str(),
                   std::strerror(errno));
      return 1;
    }
  }

  install_interrupt_handlers();
  zmq::context_t context(1);
  // redis://HOST:PORT: the fleet's output streams instead of a daemon's XPUB.
  std::optional<RedisSubscription> redis;
  zmq::socket_t socket;
  if (redis::is_redis_url(args.endpoint)) {
    Expected<RedisSubscription, Error> subscription =
        RedisSubscription::open(args.endpoint, args.stream, *wanted);
    if (!subscription) {
      std::fprintf(stderr, "%s: %s\n", me, subscription.error().message.c_str());
      return 1;
    }
    redis.emplace(std::move(subscription).value());
  } else {
    // The daemon may publish faster than we write; do not drop on a slow disk.
    Expected<zmq::socket_t, Error> opened = open_subscriber(
        context, args.endpoint, args.curve, {protocol::stream_subscription_prefix(args.stream)},
        SubscriberQueue::unbounded);
    if (!opened) {
      std::fprintf(stderr, "%s: %s\n", me, opened.error().message.c_str());
      return 2;
    }
    socket = std::move(*opened);
  }

  using Clock = std::chrono::steady_clock;
  const auto timeout = std::chrono::milliseconds(args.timeout_ms);
  RecordHandler handler(args, *wanted);
  bool timed_out = false;
  bool stopped = false;
  PublishedMessage message;
  protocol::FrameMessage frame;
  std::deque<protocol::FrameMessage>& pending = handler.pending;
  Counters& counters = handler.counters;
  // Frames go to the file in order as soon as the metadata they follow is known; the
  // recording's marker set is the first frame's, frames of another one cannot join the file.
  std::optional<protocol::MetadataMessage> layout;
  std::int64_t first_frame = 1;
  long written_frames = 0;
  long filled = 0;
  std::vector<protocol::FrameMessage> batch;
  std::vector<const protocol::FrameMessage*> batch_refs;
  const auto write_ready = [&]() -> formats::Result<void> {
    batch.clear();
    while (!pending.empty()) {
      protocol::FrameMessage& f = pending.front();
      const protocol::MetadataMessage* m = handler.metadata_of(f.session_id, f.metadata_version);
      if (m == nullptr) break;
      if (!layout) {
        layout = *m;
        first_frame = f.source_frame;
        // C3D numbers frames from 1: a source counting from 0 (or below) is numbered from 1.
        if (writer.format() == formats::FileFormat::c3d && first_frame < 1) {
          if (!args.quiet) {
            std::fprintf(stderr, "%s: the source's frames start at %lld; C3D numbers them from 1\n",
                         me, static_cast<long long>(first_frame));
          }
          first_frame = 1;
        }
      }
      if (m->marker_names == layout->marker_names &&
          f.marker_count() == layout->marker_names.size()) {
        batch.push_back(std::move(f));
      } else {
        ++counters.frames_other_markers;
      }
      pending.pop_front();
    }
    if (batch.empty()) return {};
    batch_refs.clear();
    for (const protocol::FrameMessage& f : batch) batch_refs.push_back(&f);
    const formats::Trial rows = build_trial(batch_refs, *layout, first_frame);
    if (!writer.started()) {
      if (formats::Result<void> started = writer.start(rows); !started) return started;
    }
    if (formats::Result<void> appended = writer.append(rows); !appended) return appended;
    written_frames += static_cast<long>(batch.size());
    for (engine::SampleState state : rows.states) filled += state == engine::SampleState::filled;
    return {};
  };
  // Frames received (of --frames when given); drawn only on a terminal.
  std::optional<Progress> progress;
  if (!args.quiet) progress.emplace("markerfill record", args.frames.value_or(0), "frames");
  const auto write_failed = [&](const formats::IoError& error) {
    if (progress) progress->finish();
    std::fprintf(stderr, "%s: %s; stopped\n", me, error.message.c_str());
    return 1;
  };
  // Only frames (and the end of the stream) are progress: the daemon's periodic status and
  // metadata keep arriving from a stream that has stopped delivering.
  Clock::time_point last_progress = Clock::now();

  while (!(handler.done_receiving() && handler.have_all_metadata())) {
    // Woken at least once a second, so that a pause leaves the file's counts up to date.
    const Clock::time_point give_up = last_progress + timeout;
    const Clock::time_point wake = std::min(give_up, Clock::now() + std::chrono::seconds(1));
    const ReceiveOutcome outcome =
        redis ? redis->receive(wake, message) : receive_published(socket, wake, message);
    if (outcome == ReceiveOutcome::timed_out) {
      if (Clock::now() < give_up) {
        if (formats::Result<void> counted = writer.refresh_counts(); !counted) {
          return write_failed(counted.error());
        }
        continue;
      }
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
    const long frames_before = handler.received;
    const bool ended_before = handler.ended;
    handler.set_topic(message.topic);
    protocol::dispatch(message.payload, handler, frame);
    if (handler.received != frames_before || handler.ended != ended_before) {
      last_progress = Clock::now();
      if (progress) progress->update(handler.received);
    }
    if (frames_before == 0 && handler.received > 0 && handler.joined_late > 0 && !args.quiet) {
      // Said at once: the technician can still restart the take.
      const std::string line = std::string(me) + ": " + describe_late_join(handler.joined_late) +
                               " (started after the stream)";
      if (progress) {
        progress->print_line(line);
      } else {
        std::fprintf(stderr, "%s\n", line.c_str());
      }
    }
    if (formats::Result<void> written = write_ready(); !written) {
      return write_failed(written.error());
    }
  }
  if (progress) progress->finish();
  if (formats::Result<void> written = write_ready(); !written) {
    return write_failed(written.error());
  }
  // Frames whose metadata never arrived cannot be labelled.
  counters.frames_other_markers += static_cast<long>(pending.size());
  pending.clear();
  const std::optional<protocol::MetadataMessage>& latest_metadata = handler.latest_metadata;
  const bool ended = handler.ended;

  if (handler.received == 0) {
    if (timed_out) {
      std::fprintf(stderr, "%s: no frames of stream '%s' on %s/%s within %ld ms%s\n", me,
                   args.stream.c_str(), args.endpoint.c_str(), args.topic.c_str(), args.timeout_ms,
                   curve_silence_hint(args.curve).c_str());
      return 1;
    }
    if (stopped) {
      std::fprintf(stderr, "%s: interrupted before any frame arrived\n", me);
      return 1;
    }
    layout = latest_metadata;
  }
  if (!layout) {
    std::fprintf(stderr,
                 "%s: no metadata for stream '%s' arrived within %ld ms; cannot label %ld "
                 "frames\n",
                 me, args.stream.c_str(), args.timeout_ms, handler.received);
    return 1;
  }
  if (!writer.started()) {
    // No frame was written: the file is the header of the stream's marker set.
    if (formats::Result<void> started = writer.start(build_trial({}, *layout, first_frame));
        !started) {
      std::fprintf(stderr, "%s: %s\n", me, started.error().message.c_str());
      return 1;
    }
  }
  if (formats::Result<void> finished = writer.finish(); !finished) {
    std::fprintf(stderr, "%s: %s; the file has the %ld frames written before\n", me,
                 finished.error().message.c_str(), written_frames);
    return 1;
  }
  std::vector<std::uint32_t> schedule_missing;  // versions between the first and last seen
  if (schedule_file) {
    nlohmann::json spans = nlohmann::json::array();
    std::optional<std::uint32_t> previous;
    for (const auto& [version, span] : handler.schedule) {
      for (std::uint32_t v = previous.value_or(version - 1) + 1; v < version; ++v) {
        schedule_missing.push_back(v);
      }
      previous = version;
      spans.push_back(span);
    }
    const nlohmann::json out = {{"late_swaps", handler.late_swaps}, {"schedule", spans}};
    const bool put = std::fputs((out.dump(1) + "\n").c_str(), schedule_file.get()) >= 0;
    if (std::fclose(schedule_file.release()) != 0 || !put) {
      std::fprintf(stderr, "%s: cannot write %s\n", me, args.schedule_out.c_str());
      return 1;
    }
  }
  const std::string sessions = describe_session_changes(handler.sequence.session_changes());
  if (!args.quiet) {
    const protocol::MetadataMessage& model = latest_metadata ? *latest_metadata : *layout;
    std::fprintf(
        stderr,
        "markerfill record: %ld frames of %s/%s to %s, %ld samples filled, model "
        "version %u (%s), %llu lost, %ld decode errors%s%s%s%s%s; latency capture "
        "to receipt %s\n",
        written_frames, args.stream.c_str(), args.topic.c_str(), args.output.c_str(), filled,
        model.model_version, protocol::to_string(model.model_state),
        static_cast<unsigned long long>(handler.sequence.lost()), counters.decode_errors,
        counters.frames_other_markers > 0 ? (", " + std::to_string(counters.frames_other_markers) +
                                             " frames with another marker set dropped")
                                                .c_str()
                                          : "",
        ended ? ", end of stream" : (timed_out || stopped ? ", incomplete" : ""),
        handler.ended_by_status ? " (from the daemon status)" : "",
        sessions.empty() ? "" : (", " + sessions).c_str(),
        handler.joined_late == 0 ? "" : (", " + describe_late_join(handler.joined_late)).c_str(),
        describe_latency(handler.latency).c_str());
  }
  if (!schedule_missing.empty()) {
    std::string versions;
    for (std::uint32_t v : schedule_missing) {
      versions += (versions.empty() ? "" : ",") + std::to_string(v);
    }
    std::fprintf(stderr,
                 "%s: the model schedule in %s is incomplete (versions %s never reported); "
                 "fill --model-schedule cannot reproduce the run from it\n",
                 me, args.schedule_out.c_str(), versions.c_str());
    return 1;
  }
  if (timed_out) {
    std::fprintf(stderr,
                 "%s: no frame of %s/%s for %ld ms before the end of stream; "
                 "wrote the %ld frames received\n",
                 me, args.stream.c_str(), args.topic.c_str(), args.timeout_ms, written_frames);
    return 1;
  }
  if (!sessions.empty() && !args.allow_loss) {
    // The model restarted with the daemon: the file holds two sessions' output.
    std::fprintf(stderr,
                 "%s: the daemon restarted during the recording: %s; %llu frames of %s/%s lost "
                 "in all; the file has the %ld received (--allow-loss accepts this)\n",
                 me, sessions.c_str(), static_cast<unsigned long long>(handler.sequence.lost()),
                 args.stream.c_str(), args.topic.c_str(), written_frames);
    return 3;
  }
  if (handler.sequence.lost() > 0 && !args.allow_loss) {
    std::fprintf(stderr,
                 "%s: %llu frames of %s/%s were lost on the way (gaps in the daemon's "
                 "sequence numbers); the file has the %ld received (--allow-loss accepts this)\n",
                 me, static_cast<unsigned long long>(handler.sequence.lost()), args.stream.c_str(),
                 args.topic.c_str(), written_frames);
    return 3;
  }
  return 0;
}

}  // namespace markerfill::clients
