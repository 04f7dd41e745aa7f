#include "tail_command.hpp"

#include <array>
#include <chrono>
#include <map>
#include <span>
#include <zmq.hpp>

#include "markerfill/protocol/dispatch.hpp"
#include "markerfill/protocol/end_of_stream.hpp"
#include "markerfill/protocol/frame.hpp"
#include "markerfill/protocol/metadata.hpp"
#include "markerfill/protocol/status.hpp"
#include "markerfill/protocol/topic.hpp"
#include "stream_support.hpp"

namespace markerfill::clients {

CLI::App* add_tail_command(CLI::App& app, TailArgs& args) {
  CLI::App* tail =
      app.add_subcommand("tail", "Print what markerfilld publishes, one line per message.");
  tail->add_option("--from", args.endpoint, "The daemon's output endpoint")->required();
  tail->add_option("--stream", args.stream, "Only this stream (default: all, and daemon status)")
      ->check(stream_name_check());
  tail->add_option("--frames", args.frames, "Stop after this many frames")
      ->check(CLI::PositiveNumber);
  tail->add_option("--timeout-ms", args.timeout_ms,
                   "Fail when no frame arrives for this long (default: wait forever); status "
                   "and metadata do not count")
      ->check(CLI::PositiveNumber);
  add_curve_options(*tail, args.curve);
  return tail;
}

namespace {

std::string printable(std::string_view text, std::size_t limit = 80) {
  std::string out;
  for (char c : text.substr(0, limit)) {
    const auto u = static_cast<unsigned char>(c);
    out += (u < 0x20 || u == 0x7f) ? '?' : c;
  }
  if (text.size() > limit) out += "...";
  return out;
}

double milliseconds(std::int64_t ns) {
  return static_cast<double>(ns) / 1e6;
}

void print_frame(std::FILE* out, const std::string& topic, const protocol::FrameMessage& frame,
                 std::int64_t now_ns) {
  std::array<long, protocol::max_marker_state + 1> counts{};
  for (protocol::MarkerState s : frame.states) ++counts[static_cast<std::size_t>(s)];
  std::fprintf(out, "%s seq=%llu frame=%lld meta=v%u markers=%zu", topic.c_str(),
               static_cast<unsigned long long>(frame.sequence),
               static_cast<long long>(frame.source_frame), frame.metadata_version,
               frame.marker_count());
  for (std::size_t s = 0; s < counts.size(); ++s) {
    if (counts[s] > 0) {
      std::fprintf(out, " %s=%ld", protocol::to_string(static_cast<protocol::MarkerState>(s)),
                   counts[s]);
    }
  }
  // Both ends stamp with the wall clock, so these are meaningful on one machine (or with
  // synchronised clocks).
  if (frame.capture_time_ns != 0) {
    std::fprintf(out, " latency=%.3fms", milliseconds(now_ns - frame.capture_time_ns));
  }
  if (frame.receive_time_ns != 0 && frame.publish_time_ns != 0) {
    std::fprintf(out, " daemon=%.3fms",
                 milliseconds(frame.publish_time_ns - frame.receive_time_ns));
  }
  std::fputc('\n', out);
}

// Prints every message of the subscription, one line each.
class TailPrinter final : public protocol::MessageHandler {
 public:
  explicit TailPrinter(std::FILE* out) : out_(out) {}

  void set_message(const std::string& topic, std::size_t bytes) {
    topic_raw_ = &topic;
    topic_ = printable(topic);
    bytes_ = bytes;
  }

  bool wants(const protocol::MessageHeader& header) override {
    if (!protocol::topic_matches(*topic_raw_, header)) {
      report("topic does not match the payload");
      return false;
    }
    return true;
  }
  void on_malformed(const protocol::MessageHeader* /*header*/,
                    protocol::DecodeError error) override {
    report(protocol::to_string(error));
  }
  void on_frame(const protocol::MessageHeader& header, protocol::FrameMessage& frame) override {
    const std::int64_t now_ns = unix_time_ns();
    print_frame(out_, topic_, frame, now_ns);
    ++frames_seen;
    if (frame.capture_time_ns != 0) latency.record(now_ns - frame.capture_time_ns);
    std::string key(header.stream);
    key += frame.smoothed ? "/smoothed" : "/live";
    sequences[key].observe(frame.session_id, frame.sequence);
  }
  void on_metadata(const protocol::MessageHeader& /*header*/,
                   protocol::MetadataMessage& meta) override {
    std::fprintf(out_, "%s v%u session=%llu markers=%zu rate=%gHz model=%s/v%u source=\"%s\"\n",
                 topic_.c_str(), meta.metadata_version,
                 static_cast<unsigned long long>(meta.session_id), meta.marker_names.size(),
                 meta.rate_hz, protocol::to_string(meta.model_state), meta.model_version,
                 printable(meta.source).c_str());
  }
  void on_status(const protocol::MessageHeader& /*header*/,
                 protocol::StatusMessage& status) override {
    std::fprintf(out_, "%s session=%llu time_ns=%lld \"%s\" %s\n", topic_.c_str(),
                 static_cast<unsigned long long>(status.session_id),
                 static_cast<long long>(status.time_ns), printable(status.message).c_str(),
                 printable(status.details.dump(), 400).c_str());
  }
  void on_end_of_stream(const protocol::MessageHeader& /*header*/,
                        protocol::EndOfStreamMessage& end) override {
    std::fprintf(out_, "%s session=%llu frames=%llu last_frame=%lld\n", topic_.c_str(),
                 static_cast<unsigned long long>(end.session_id),
                 static_cast<unsigned long long>(end.frame_count),
                 static_cast<long long>(end.last_source_frame));
  }
  void on_control(const protocol::MessageHeader& /*header*/,
                  protocol::ControlMessage& /*control*/) override {
    report("unexpected message type");
  }

  void report(const char* problem) {
    ++decode_errors;
    std::fprintf(out_, "! %s: %s (%zu bytes)\n", topic_.c_str(), problem, bytes_);
  }

  long frames_seen = 0;
  long decode_errors = 0;
  protocol::LatencyHistogram latency;                // capture → receipt here
  std::map<std::string, SequenceTracker> sequences;  // by "<stream>/<topic>"

 private:
  std::FILE* out_;
  const std::string* topic_raw_ = nullptr;
  std::string topic_;
  std::size_t bytes_ = 0;
};

}  // namespace

int run_tail_command(const TailArgs& args, std::FILE* out) {
  const char* const me = "markerfill tail";
  install_interrupt_handlers();
  zmq::context_t context(1);
  // A slow terminal must not turn into lost frames: queue here, not at the daemon.
  Expected<zmq::socket_t, Error> opened = open_subscriber(
      context, args.endpoint, args.curve,
      {args.stream.empty() ? std::string() : protocol::stream_subscription_prefix(args.stream)},
      SubscriberQueue::unbounded);
  if (!opened) {
    std::fprintf(stderr, "%s: %s\n", me, opened.error().message.c_str());
    return 2;
  }
  zmq::socket_t& socket = *opened;

  using Clock = std::chrono::steady_clock;
  long messages = 0;
  int exit_code = 0;
  PublishedMessage message;
  protocol::FrameMessage frame;
  TailPrinter printer(out);
  Clock::time_point last_frame = Clock::now();
  while (!args.frames || printer.frames_seen < *args.frames) {
    std::optional<Clock::time_point> deadline;
    if (args.timeout_ms) deadline = last_frame + std::chrono::milliseconds(*args.timeout_ms);
    const ReceiveOutcome outcome = receive_published(socket, deadline, message);
    if (outcome == ReceiveOutcome::interrupted) break;
    if (outcome == ReceiveOutcome::timed_out) {
      std::fprintf(stderr, "%s: no frame from %s for %ld ms%s\n", me, args.endpoint.c_str(),
                   *args.timeout_ms, curve_silence_hint(args.curve).c_str());
      exit_code = 1;
      break;
    }
    ++messages;
    if (outcome == ReceiveOutcome::malformed) {
      ++printer.decode_errors;
      std::fprintf(out, "! message that is not [topic, payload]\n");
      std::fflush(out);
      continue;
    }
    const long frames_before = printer.frames_seen;
    printer.set_message(message.topic, message.payload.size());
    protocol::dispatch(message.payload, printer, frame);
    if (printer.frames_seen != frames_before) last_frame = Clock::now();
    std::fflush(out);
  }
  if (printer.decode_errors > 0) {
    std::fprintf(stderr, "%s: %ld of %ld messages could not be decoded\n", me,
                 printer.decode_errors, messages);
  }
  std::uint64_t lost = 0;
  for (const auto& [key, tracker] : printer.sequences) lost += tracker.lost();
  std::fprintf(stderr, "%s: %ld frames, %llu lost; latency capture to receipt %s\n", me,
               printer.frames_seen, static_cast<unsigned long long>(lost),
               describe_latency(printer.latency).c_str());
  return exit_code;
}

}  // namespace markerfill::clients
