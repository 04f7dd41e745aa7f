#include "bridge_osc_command.hpp"

#include <lo/lo.h>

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

namespace markerfill::clients {

namespace {

const char* const me = "markerfill bridge osc";
using Clock = std::chrono::steady_clock;

// Seconds from the NTP epoch (1900) to the Unix epoch (1970), for OSC timetags.
constexpr std::uint64_t ntp_unix_offset_s = 2208988800ULL;

// An OSC address part from a marker label: characters OSC reserves for patterns and
// separators (space # * , / ? [ ] { }) and control characters become '_'.
std::string address_part(const std::string& label) {
  std::string out;
  for (char c : label) {
    const auto u = static_cast<unsigned char>(c);
    const bool reserved = u <= 0x20 || u == 0x7f || c == '#' || c == '*' || c == ',' || c == '/' ||
                          c == '?' || c == '[' || c == ']' || c == '{' || c == '}';
    out += reserved ? '_' : c;
  }
  return out;
}

lo_timetag timetag_of(std::int64_t unix_ns) {
  if (unix_ns <= 0) return LO_TT_IMMEDIATE;
  const auto ns = static_cast<std::uint64_t>(unix_ns);
  lo_timetag t;
  t.sec = static_cast<std::uint32_t>(ns / 1'000'000'000ULL + ntp_unix_offset_s);
  t.frac = static_cast<std::uint32_t>(((ns % 1'000'000'000ULL) << 32) / 1'000'000'000ULL);
  return t;
}

struct AddressDeleter {
  void operator()(lo_address a) const { lo_address_free(a); }
};

}  // namespace

CLI::App* add_bridge_osc_command(CLI::App& bridge, BridgeOscArgs& args) {
  CLI::App* cmd = bridge.add_subcommand(
      "osc", "Send one stream of markerfilld as OSC bundles (TouchDesigner, Max, Unity, Unreal).");
  cmd->footer(
      "Example (an OSC receiver on port 9000 of this machine):\n"
      "  markerfill bridge osc --from tcp://127.0.0.1:5556 --stream motive \\\n"
      "      --to udp://127.0.0.1:9000\n"
      "One bundle per frame, timetag = capture time; per marker the message\n"
      "  /markerfill/<stream>/<label> ,fffsf x y z state sd   (mm; NaN = no estimate)\n"
      "and /markerfill/<stream>/frame ,hh source_frame sequence.");
  cmd->add_option("--from", args.endpoint,
                  "The daemon's output endpoint, e.g. tcp://127.0.0.1:5556")
      ->required();
  cmd->add_option("--stream", args.stream, "Stream name")->required()->check(stream_name_check());
  cmd->add_option("--to", args.to, "The OSC receiver, udp://HOST:PORT")->required();
  cmd->add_flag("--live", args.live,
                "Send the causal filter's frames (lowest latency) instead of the smoothed ones");
  cmd->add_option("--prefix", args.prefix, "OSC address prefix")->capture_default_str();
  cmd->add_option("--frames", args.max_frames, "Stop after this many frames")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--status-period", args.status_period_s,
                  "Seconds between status lines on stderr (0 = at exit only)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_flag("-q,--quiet", args.quiet, "No status lines (faults are still reported)");
  add_curve_options(*cmd, args.curve);
  return cmd;
}

int run_bridge_osc_command(const BridgeOscArgs& args) {
  const std::string scheme = "udp://";
  const std::size_t colon = args.to.rfind(':');
  if (args.to.rfind(scheme, 0) != 0 || colon == std::string::npos || colon <= scheme.size() ||
      colon + 1 >= args.to.size()) {
    std::fprintf(stderr, "%s: --to '%s' is not udp://HOST:PORT\n", me, args.to.c_str());
    return 2;
  }
  if (args.prefix.empty() || args.prefix[0] != '/' || args.prefix.back() == '/') {
    std::fprintf(stderr, "%s: --prefix '%s' must start with '/' and not end with one\n", me,
                 args.prefix.c_str());
    return 2;
  }
  const std::string host = args.to.substr(scheme.size(), colon - scheme.size());
  const std::string port = args.to.substr(colon + 1);
  std::unique_ptr<std::remove_pointer_t<lo_address>, AddressDeleter> target(
      lo_address_new(host.c_str(), port.c_str()));
  if (!target) {
    std::fprintf(stderr, "%s: cannot use OSC receiver %s\n", me, args.to.c_str());
    return 2;
  }

  install_interrupt_handlers();
  zmq::context_t context(1);
  const std::string frame_topic = protocol::topic(
      args.stream, args.live ? protocol::TopicKind::live : protocol::TopicKind::smoothed);
  const std::string meta_topic = protocol::topic(args.stream, protocol::TopicKind::meta);
  Expected<zmq::socket_t, Error> opened = open_subscriber(
      context, args.endpoint, args.curve, {frame_topic, meta_topic}, SubscriberQueue::bounded);
  if (!opened) {
    std::fprintf(stderr, "%s: %s\n", me, opened.error().message.c_str());
    return 2;
  }
  zmq::socket_t& socket = *opened;

  // Addresses per metadata version (frames name the version their markers follow).
  std::map<std::uint32_t, std::vector<std::string>> addresses;
  const std::string base = args.prefix + "/" + args.stream + "/";
  const std::string frame_address = base + "frame";
  std::uint64_t frames_in = 0;
  std::uint64_t bundles_sent = 0;
  std::uint64_t send_errors = 0;
  std::uint64_t undecodable = 0;
  std::uint64_t without_metadata = 0;
  auto status = [&](const char* when) {
    std::fprintf(stderr,
                 "%s: %s%llu frames in, %llu bundles sent to %s, %llu send errors, %llu "
                 "undecodable, %llu before their metadata\n",
                 me, when, static_cast<unsigned long long>(frames_in),
                 static_cast<unsigned long long>(bundles_sent), args.to.c_str(),
                 static_cast<unsigned long long>(send_errors),
                 static_cast<unsigned long long>(undecodable),
                 static_cast<unsigned long long>(without_metadata));
  };

  StatusTicker status_ticker(args.status_period_s);
  PublishedMessage message;
  while (!args.max_frames || bundles_sent < static_cast<std::uint64_t>(*args.max_frames)) {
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
      std::vector<std::string>& list = addresses[meta->metadata_version];
      list.clear();
      for (const std::string& name : meta->marker_names) list.push_back(base + address_part(name));
      // Keep the few newest versions: frames in flight may still name the one before.
      while (addresses.size() > 4) addresses.erase(addresses.begin());
      continue;
    }
    auto* frame = std::get_if<protocol::FrameMessage>(&*decoded);
    if (frame == nullptr) continue;
    ++frames_in;
    const auto known = addresses.find(frame->metadata_version);
    if (known == addresses.end() || known->second.size() != frame->marker_count()) {
      ++without_metadata;
      continue;
    }
    lo_bundle bundle = lo_bundle_new(timetag_of(frame->capture_time_ns));
    lo_message header = lo_message_new();
    lo_message_add_int64(header, frame->source_frame);
    lo_message_add_int64(header, static_cast<std::int64_t>(frame->sequence));
    lo_bundle_add_message(bundle, frame_address.c_str(), header);
    for (std::size_t k = 0; k < frame->marker_count(); ++k) {
      lo_message m = lo_message_new();
      for (int a = 0; a < 3; ++a) {
        lo_message_add_float(
            m, static_cast<float>(frame->positions_mm[3 * k + static_cast<std::size_t>(a)]));
      }
      lo_message_add_string(m, protocol::to_string(frame->states[k]));
      lo_message_add_float(m, frame->has_sd() ? frame->sd_mm[k] : std::nanf(""));
      lo_bundle_add_message(bundle, known->second[k].c_str(), m);
    }
    if (lo_send_bundle(target.get(), bundle) < 0) {
      if (++send_errors <= 10) {
        std::fprintf(stderr, "%s: cannot send to %s: %s\n", me, args.to.c_str(),
                     lo_address_errstr(target.get()));
      }
    } else {
      ++bundles_sent;
    }
    lo_bundle_free_recursive(bundle);
  }
  if (!args.quiet) status("end: ");
  return 0;
}

}  // namespace markerfill::clients
