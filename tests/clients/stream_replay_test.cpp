// markerfill replay against a test PULL socket: message order and content (never timing).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <thread>
#include <variant>
#include <vector>
#include <zmq.hpp>

#include "markerfill/formats/trial_io.hpp"
#include "markerfill/protocol/codec.hpp"
#include "replay_command.hpp"
#include "stream_test_support.hpp"

namespace markerfill::clients {
namespace {

using protocol::EndOfStreamMessage;
using protocol::FrameMessage;
using protocol::MetadataMessage;

struct Received {
  std::vector<protocol::Message> messages;  // in arrival order
  int exit_code = -1;
};

// Runs the replay in a thread against a bound PULL socket and collects everything up to and
// including the EndOfStream (or a 20 s silence, which fails the test).
Received replay_into_pull(ReplayArgs args) {
  zmq::context_t context(1);
  zmq::socket_t pull(context, zmq::socket_type::pull);
  pull.set(zmq::sockopt::rcvtimeo, 20000);
  pull.set(zmq::sockopt::linger, 0);
  args.endpoint = testing::bind_loopback(pull);
  args.quiet = true;
  args.status_from = "none";  // a bare PULL socket publishes no daemon status
  Received received;
  std::thread sender([&] { received.exit_code = run_replay_command(args); });
  while (true) {
    zmq::message_t part;
    if (!pull.recv(part, zmq::recv_flags::none)) {
      ADD_FAILURE() << "no message for 20 s";
      break;
    }
    EXPECT_FALSE(part.more()) << "producer messages are single-part";
    const std::span<const std::byte> bytes(static_cast<const std::byte*>(part.data()), part.size());
    protocol::DecodeResult<protocol::Message> decoded = protocol::decode(bytes);
    if (!decoded) {
      ADD_FAILURE() << "undecodable message: " << protocol::to_string(decoded.error());
      continue;
    }
    received.messages.push_back(std::move(decoded).value());
    if (std::holds_alternative<EndOfStreamMessage>(received.messages.back())) break;
  }
  sender.join();
  return received;
}

formats::Trial read_mm(const std::filesystem::path& path) {
  formats::Result<formats::Trial> read = formats::read_trial(path);
  EXPECT_TRUE(read.ok()) << (read.ok() ? "" : read.error().message);
  formats::Trial trial = std::move(read).value();
  const std::optional<double> mm = formats::millimetres_per_unit(trial.units);
  EXPECT_TRUE(mm.has_value()) << trial.units;
  trial.positions *= mm.value_or(1.0);
  return trial;
}

// Checks metadata first, `passes` × every frame in order, then one EndOfStream.
void expect_replay_of(const Received& received, const formats::Trial& trial_mm,
                      const std::string& stream, long passes, double rate_hz) {
  ASSERT_EQ(received.exit_code, 0);
  ASSERT_FALSE(received.messages.empty());
  const auto* metadata = std::get_if<MetadataMessage>(&received.messages.front());
  ASSERT_NE(metadata, nullptr) << "metadata must come first";
  EXPECT_EQ(metadata->stream, stream);
  EXPECT_EQ(metadata->marker_names, trial_mm.labels);
  EXPECT_EQ(metadata->rate_hz, rate_hz);
  EXPECT_EQ(metadata->session_id, 0u);
  EXPECT_FALSE(metadata->source.empty());

  const std::ptrdiff_t frames = trial_mm.frame_count();
  const std::ptrdiff_t markers = trial_mm.marker_count();
  std::uint64_t next_sequence = 0;
  std::int64_t last_capture_ns = 0;
  for (std::size_t i = 1; i + 1 < received.messages.size(); ++i) {
    if (const auto* again = std::get_if<MetadataMessage>(&received.messages[i])) {
      EXPECT_EQ(*again, *metadata) << "repeated metadata must not change";
      continue;
    }
    const auto* frame = std::get_if<FrameMessage>(&received.messages[i]);
    ASSERT_NE(frame, nullptr) << "message " << i << " is neither frame nor metadata";
    const std::ptrdiff_t t = static_cast<std::ptrdiff_t>(next_sequence) % frames;
    EXPECT_EQ(frame->stream, stream);
    EXPECT_EQ(frame->sequence, next_sequence);
    EXPECT_EQ(frame->source_frame, trial_mm.first_frame + t);
    EXPECT_EQ(frame->metadata_version, metadata->metadata_version);
    EXPECT_EQ(frame->session_id, 0u);
    EXPECT_EQ(frame->receive_time_ns, 0);
    EXPECT_EQ(frame->publish_time_ns, 0);
    EXPECT_FALSE(frame->smoothed);
    EXPECT_FALSE(frame->has_sd());
    EXPECT_GT(frame->capture_time_ns, 0);
    EXPECT_GE(frame->capture_time_ns, last_capture_ns);
    last_capture_ns = frame->capture_time_ns;
    ASSERT_EQ(frame->marker_count(), static_cast<std::size_t>(markers));
    for (std::ptrdiff_t m = 0; m < markers; ++m) {
      const bool observed = engine::marker_observed(trial_mm.positions, t, m);
      const std::size_t k = static_cast<std::size_t>(m);
      ASSERT_EQ(frame->states[k],
                observed ? protocol::MarkerState::observed : protocol::MarkerState::missing)
          << "frame " << t << " marker " << m;
      for (int axis = 0; axis < 3; ++axis) {
        const double sent = frame->positions_mm[3 * k + static_cast<std::size_t>(axis)];
        if (observed) {
          ASSERT_EQ(sent, trial_mm.positions(t, 3 * m + axis));
        } else {
          ASSERT_TRUE(std::isnan(sent));
        }
      }
    }
    ++next_sequence;
  }
  EXPECT_EQ(next_sequence, static_cast<std::uint64_t>(passes * frames));
  const auto* end = std::get_if<EndOfStreamMessage>(&received.messages.back());
  ASSERT_NE(end, nullptr);
  EXPECT_EQ(end->stream, stream);
  EXPECT_EQ(end->frame_count, static_cast<std::uint64_t>(passes * frames));
  EXPECT_EQ(end->last_source_frame, trial_mm.first_frame + frames - 1);
}

// A small synthetic recording in centimetres with holes, written as CSV.
formats::Trial synthetic_trial(unsigned seed, std::ptrdiff_t frames, std::ptrdiff_t markers) {
  formats::Trial trial;
  for (std::ptrdiff_t m = 0; m < markers; ++m) trial.labels.push_back("M" + std::to_string(m));
  trial.rate_hz = 250.0;
  trial.units = "cm";
  trial.first_frame = 17;
  std::srand(seed);
  trial.positions = engine::FrameMatrix::Random(frames, 3 * markers) * 100.0;
  for (std::ptrdiff_t t = 0; t < frames; ++t) {
    for (std::ptrdiff_t m = 0; m < markers; ++m) {
      if ((t * 7 + m * 3 + static_cast<std::ptrdiff_t>(seed)) % 11 == 0) {
        trial.positions.block(t, 3 * m, 1, 3).setConstant(std::nan(""));
      }
    }
  }
  return trial;
}

TEST(StreamReplay, RealFileAtMaxRateArrivesCompleteAndInOrder) {
  const std::filesystem::path input =
      std::filesystem::path(MARKERFILL_TEST_DATA_DIR) / "ktk_derrick_tennis-serve-nan.c3d";
  const formats::Trial trial_mm = read_mm(input);
  ASSERT_GT(trial_mm.frame_count(), 100);
  ReplayArgs args;
  args.input = input.string();
  args.rate = "max";
  const Received received = replay_into_pull(args);
  expect_replay_of(received, trial_mm, "ktk_derrick_tennis-serve-nan", 1, trial_mm.rate_hz);
}

TEST(StreamReplay, SyntheticCsvAtGivenRatesAndSizes) {
  testing::TempDir dir;
  for (unsigned seed = 0; seed < 4; ++seed) {
    // At least 2 frames: a CSV states its rate through the time column.
    const std::ptrdiff_t frames = 2 + 13 * seed;
    const std::ptrdiff_t markers = 1 + 2 * seed;
    const std::filesystem::path input = dir.file("synthetic" + std::to_string(seed) + ".csv");
    ASSERT_TRUE(formats::write_trial(input, synthetic_trial(seed, frames, markers)).ok());
    formats::ReadOptions cm;
    cm.fallback_units = "cm";
    formats::Trial trial_mm = formats::read_trial(input, cm).value();
    trial_mm.positions *= 10.0;
    ReplayArgs args;
    args.input = input.string();
    args.units = "cm";
    args.rate = seed % 2 == 0 ? "2000" : "max";
    args.stream = "synthetic.s" + std::to_string(seed);
    SCOPED_TRACE(args.rate);
    const Received received = replay_into_pull(args);
    expect_replay_of(received, trial_mm, args.stream, 1, 250.0);
  }
}

TEST(StreamReplay, LoopContinuesSequenceAndRestartsSourceFrames) {
  testing::TempDir dir;
  const std::filesystem::path input = dir.file("loop.csv");
  ASSERT_TRUE(formats::write_trial(input, synthetic_trial(3, 9, 2)).ok());
  formats::ReadOptions cm;
  cm.fallback_units = "cm";
  formats::Trial trial_mm = formats::read_trial(input, cm).value();
  trial_mm.positions *= 10.0;
  ReplayArgs args;
  args.input = input.string();
  args.units = "cm";
  args.rate = "max";
  args.loop = true;
  args.passes = 3;
  const Received received = replay_into_pull(args);
  expect_replay_of(received, trial_mm, "loop", 3, 250.0);
}

TEST(StreamReplay, MetadataRepeatsOnItsPeriod) {
  testing::TempDir dir;
  const std::filesystem::path input = dir.file("periodic.csv");
  ASSERT_TRUE(formats::write_trial(input, synthetic_trial(1, 30, 1)).ok());
  ReplayArgs args;
  args.input = input.string();
  args.units = "cm";
  args.rate = "300";  // 0.1 s in all
  args.metadata_period_s = 0.02;
  const Received received = replay_into_pull(args);
  ASSERT_EQ(received.exit_code, 0);
  long metadata = 0;
  for (const protocol::Message& m : received.messages) {
    metadata += std::holds_alternative<MetadataMessage>(m);
  }
  // Timing-independent bound: at least the first one, at most one per frame plus the first.
  EXPECT_GE(metadata, 2);
  EXPECT_LE(metadata, 31);
}

TEST(StreamReplay, OcclusionPunchesGapsIntoTheSentFrames) {
  testing::TempDir dir;
  const std::filesystem::path input = dir.file("occlude.csv");
  formats::Trial trial = synthetic_trial(5, 20, 3);
  trial.positions.setConstant(12.5);  // no holes of its own
  ASSERT_TRUE(formats::write_trial(input, trial).ok());
  ReplayArgs args;
  args.input = input.string();
  args.units = "cm";
  args.rate = "max";
  args.occlude = "M1:4:3,2:19:1";
  formats::Trial expected = trial;
  expected.positions *= 10.0;
  expected.positions.block(4, 3, 3, 3).setConstant(std::nan(""));
  expected.positions.block(19, 6, 1, 3).setConstant(std::nan(""));
  int code = -1;
  Received received;
  const std::vector<std::string> lines = testing::stderr_lines_of([&] {
    args.quiet = false;
    zmq::context_t context(1);
    zmq::socket_t pull(context, zmq::socket_type::pull);
    pull.set(zmq::sockopt::rcvtimeo, 20000);
    pull.set(zmq::sockopt::linger, 0);
    args.endpoint = testing::bind_loopback(pull);
    args.status_from = "none";
    std::thread sender([&] { code = run_replay_command(args); });
    while (true) {
      zmq::message_t part;
      if (!pull.recv(part, zmq::recv_flags::none)) break;
      protocol::DecodeResult<protocol::Message> decoded = protocol::decode(
          std::span<const std::byte>(static_cast<const std::byte*>(part.data()), part.size()));
      if (!decoded) break;
      received.messages.push_back(std::move(decoded).value());
      if (std::holds_alternative<EndOfStreamMessage>(received.messages.back())) break;
    }
    sender.join();
  });
  received.exit_code = code;
  expect_replay_of(received, expected, "occlude", 1, 250.0);
  // One line per gap, then the summary.
  ASSERT_EQ(lines.size(), 3u);
  EXPECT_NE(lines[0].find("M1 frames 4..6 (3)"), std::string::npos) << lines[0];
  EXPECT_NE(lines[1].find("M2 frames 19..19 (1)"), std::string::npos) << lines[1];
}

TEST(StreamReplay, UnreachableDaemonIsExitOne) {
  testing::TempDir dir;
  const std::filesystem::path input = dir.file("lonely.csv");
  ASSERT_TRUE(formats::write_trial(input, synthetic_trial(2, 3, 1)).ok());
  // A bound but never-accepting endpoint is hard to make portable; a port nobody listens on
  // is refused at once and ZeroMQ keeps retrying, so the first send times out.
  zmq::context_t context(1);
  zmq::socket_t probe(context, zmq::socket_type::pull);
  const std::string endpoint = testing::bind_loopback(probe);
  probe.unbind(endpoint);
  probe.close();
  ReplayArgs args;
  args.input = input.string();
  args.units = "cm";
  args.endpoint = endpoint;
  args.rate = "max";
  args.timeout_ms = 300;
  args.status_from = "none";
  int code = -1;
  const std::vector<std::string> lines =
      testing::stderr_lines_of([&] { code = run_replay_command(args); });
  EXPECT_EQ(code, 1);
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_NE(lines[0].find("accepted no metadata"), std::string::npos) << lines[0];
}

// Without a daemon status to watch, a stream the daemon refused would end in exit 0: replay
// refuses to send unchecked unless told (--status-from none), whatever the endpoints.
TEST(StreamReplay, NoDaemonStatusToWatchIsExitOneBeforeSending) {
  testing::TempDir dir;
  const std::filesystem::path input = dir.file("unwatched.csv");
  ASSERT_TRUE(formats::write_trial(input, synthetic_trial(2, 3, 1)).ok());
  zmq::context_t context(1);
  zmq::socket_t pull(context, zmq::socket_type::pull);
  pull.set(zmq::sockopt::rcvtimeo, 200);
  pull.set(zmq::sockopt::linger, 0);
  const std::string endpoint = testing::bind_loopback(pull);
  zmq::socket_t silent(context, zmq::socket_type::xpub);  // an output with no daemon behind it
  silent.set(zmq::sockopt::linger, 0);
  const std::string output = testing::bind_loopback(silent);
  for (const std::string& status_from : {std::string(), output, std::string("ipc-less")}) {
    ReplayArgs args;
    args.input = input.string();
    args.units = "cm";
    args.endpoint = endpoint;
    args.rate = "max";
    args.timeout_ms = 300;
    args.status_from = status_from == "ipc-less" ? std::string() : status_from;
    if (status_from == "ipc-less") args.endpoint = "ipc:///nonexistent/markerfill-test";
    int code = -1;
    const std::vector<std::string> lines =
        testing::stderr_lines_of([&] { code = run_replay_command(args); });
    EXPECT_EQ(code, 1) << status_from;
    ASSERT_EQ(lines.size(), 1U) << status_from;
    EXPECT_NE(lines[0].find("no daemon status from"), std::string::npos) << lines[0];
    EXPECT_NE(lines[0].find("--status-from"), std::string::npos) << lines[0];
  }
  zmq::message_t message;
  EXPECT_FALSE(pull.recv(message, zmq::recv_flags::none)) << "nothing is sent unchecked";
}

TEST(StreamReplay, MissingFileIsExitOne) {
  ReplayArgs args;
  args.input = "/nonexistent/none.c3d";
  args.endpoint = "tcp://127.0.0.1:1";
  int code = -1;
  const std::vector<std::string> lines =
      testing::stderr_lines_of([&] { code = run_replay_command(args); });
  EXPECT_EQ(code, 1);
  EXPECT_EQ(lines.size(), 1u);
}

}  // namespace
}  // namespace markerfill::clients
