// Undecodable and implausible input is counted (per reason, in the status), never stops the
// stream, and the valid frames around it are filled exactly as without it.
#include <gtest/gtest.h>

#include <random>

#include "test_support.hpp"

namespace markerfill::server::test {
namespace {

using namespace std::chrono_literals;

std::vector<std::byte> encoded(const protocol::Message& message) {
  std::vector<std::byte> bytes;
  EXPECT_TRUE(protocol::encode(message, bytes).ok());
  return bytes;
}

TEST(DaemonHostileInput, BadMessagesAreCountedAndValidFramesStillFilled) {
  std::optional<Recording> recording = load_recording("ktk_derrick_tennis-serve-nan.c3d", 360);
  ASSERT_TRUE(recording);
  const std::string stream = "hostile";
  Config config = loopback_config();
  config.max_message_bytes = 64 * 1024;
  config.warmup_frames = 100;
  config.lag_frames = 10;
  DaemonThread daemon(config);
  ASSERT_TRUE(daemon.ok());
  zmq::context_t context;
  Subscriber subscriber(context, daemon.output(), {stream + "/"});
  ASSERT_TRUE(subscriber.wait_until_connected(5s));
  Producer producer(context, daemon.input());
  producer.send_metadata(stream, *recording);

  // What the filler should see: the accepted frames, rejected samples as missing.
  engine::FrameMatrix accepted(0, recording->frames_mm.cols());
  std::vector<std::vector<std::uint32_t>> rejected;
  auto accept = [&](std::ptrdiff_t t, std::vector<std::uint32_t> markers) {
    accepted.conservativeResize(accepted.rows() + 1, Eigen::NoChange);
    accepted.row(accepted.rows() - 1) = recording->frames_mm.row(t);
    for (std::uint32_t k : markers) {
      accepted.row(accepted.rows() - 1).segment(3 * k, 3).setConstant(std::nan(""));
    }
    rejected.push_back(std::move(markers));
  };

  std::mt19937_64 rng(7);
  std::uint64_t sequence = 0;
  std::ptrdiff_t t = 0;
  for (; t < 150; ++t, ++sequence) {
    producer.send_frame(stream, *recording, t, sequence);
    accept(t, {});
  }
  const protocol::FrameMessage valid = input_frame(stream, *recording, t, sequence);
  const std::vector<std::byte> valid_bytes = encoded(valid);

  // Garbage of many sizes (random bytes never start with the magic).
  for (std::size_t size : {0, 1, 5, 12, 13, 64, 1000}) {
    std::vector<std::byte> garbage(size);
    for (std::byte& b : garbage) b = static_cast<std::byte>(rng() & 0x3f);
    producer.send_bytes(garbage);
  }
  // Every truncation of a valid frame (a few of them).
  for (std::size_t cut : {std::size_t{13}, std::size_t{60}, valid_bytes.size() - 1}) {
    producer.send_bytes(
        std::vector<std::byte>(valid_bytes.begin(), valid_bytes.begin() + static_cast<long>(cut)));
  }
  std::vector<std::byte> wrong_version = valid_bytes;
  wrong_version[4] = std::byte{1};  // the previous protocol version
  producer.send_bytes(wrong_version);
  std::vector<std::byte> bad_state = valid_bytes;
  // The last marker state: before the N predictor bytes that end a frame without sd.
  bad_state[bad_state.size() - 1 - valid.marker_count()] = std::byte{9};
  producer.send_bytes(bad_state);
  std::vector<std::byte> oversized(config.max_message_bytes + 100, std::byte{0});
  std::copy(valid_bytes.begin(), valid_bytes.begin() + 13, oversized.begin());
  producer.send_bytes(oversized);
  protocol::FrameMessage fewer = valid;
  fewer.positions_mm.resize(fewer.positions_mm.size() - 3);
  fewer.states.pop_back();
  producer.send(fewer);
  protocol::FrameMessage daemon_fields = valid;
  daemon_fields.session_id = 5;
  producer.send(daemon_fields);
  protocol::FrameMessage unknown = valid;
  unknown.stream = "nobody";
  producer.send(unknown);
  producer.send_bytes(std::vector<std::byte>{std::byte{'{'}, std::byte{'}'}});
  // Metadata asking for more than the daemon will hold.
  protocol::MetadataMessage huge;
  huge.stream = "huge";
  huge.rate_hz = 100.0;
  for (int k = 0; k < 600; ++k) {
    std::string name = "m";  // not "m" + to_string: GCC 12 -Wrestrict false positive at -O3
    name += std::to_string(k);
    huge.marker_names.push_back(name);
  }
  producer.send(huge);
  huge.marker_names.resize(3);
  huge.rate_hz = 1e7;
  producer.send(huge);

  // Implausible samples: partly non-finite (NaN, Inf) and absurd magnitudes.
  protocol::FrameMessage implausible = valid;
  implausible.positions_mm[3 * 2 + 1] = std::nan("");
  implausible.positions_mm[3 * 5 + 0] = std::numeric_limits<double>::infinity();
  implausible.positions_mm[3 * 5 + 2] = -std::numeric_limits<double>::infinity();
  implausible.positions_mm[3 * 9 + 2] = 5e9;
  producer.send(implausible);
  accept(t, {2, 5, 9});
  ++t;
  ++sequence;

  // A duplicate, then a gap of 3 sequence numbers.
  producer.send_frame(stream, *recording, t - 1, sequence - 1);
  sequence += 3;
  for (; t < recording->frames_mm.rows(); ++t, ++sequence) {
    producer.send_frame(stream, *recording, t, sequence);
    accept(t, {});
  }
  producer.send_end(stream, sequence, 0);

  const Collected got = collect_until_eos(subscriber, stream, 5s, 60s);
  ASSERT_TRUE(got.eos);
  const engine::StreamingOptions options =
      as_served(stream_options(config, recording->rate_hz), got);
  const ReferenceRun reference = run_reference(accepted, options);
  expect_frames_match(got.live, reference.live, false, 1e-3, rejected);
  expect_frames_match(got.smoothed, reference.smoothed, true, 1e-3, rejected);

  // The rejected samples were filled (position = the estimate).
  const protocol::FrameMessage& smoothed = got.smoothed.at(150);
  for (std::size_t k : {2, 5, 9}) {
    EXPECT_EQ(smoothed.states[k], protocol::MarkerState::input_rejected);
    EXPECT_TRUE(std::isfinite(smoothed.positions_mm[3 * k + 1]));
  }

  ASSERT_FALSE(got.status.empty());
  const nlohmann::json& details = got.status.back().details;
  EXPECT_EQ(details["malformed"]["bad_state"], 1);
  EXPECT_EQ(details["rejected_frames"]["marker_count_mismatch"], 1);
  EXPECT_EQ(details["rejected_frames"]["daemon_fields_set"], 1);
  EXPECT_EQ(details["rejected_samples"]["partly_non_finite"], 2);
  EXPECT_EQ(details["rejected_samples"]["absurd_magnitude"], 1);
  EXPECT_EQ(details["sequence"]["duplicates"], 1);
  EXPECT_EQ(details["sequence"]["gaps"], 1);
  EXPECT_EQ(details["sequence"]["frames_lost"], 3);
  EXPECT_EQ(details["frames_accepted"], accepted.rows());
  EXPECT_EQ(details["smoothed_out"], accepted.rows());

  daemon.stop();
  const DaemonCounters& counters = daemon.daemon().counters();
  EXPECT_EQ(counters.malformed.get("too_short"), 5U);  // sizes 0, 1, 5, 12 and "{}"
  EXPECT_EQ(counters.malformed.get("bad_magic"), 3U);  // sizes 13, 64, 1000
  EXPECT_EQ(counters.malformed.get("bad_length"), 3U);
  EXPECT_EQ(counters.malformed.get("unsupported_version"), 1U);
  EXPECT_EQ(counters.malformed.get("too_large"), 1U);
  EXPECT_EQ(counters.malformed.get("bad_state"), 1U);
  EXPECT_EQ(counters.rejected.get("unknown_stream"), 1U);
  EXPECT_EQ(counters.rejected.get("too_many_markers"), 1U);
  EXPECT_EQ(counters.rejected.get("rate_too_high"), 1U);
  EXPECT_EQ(daemon.daemon().streams().count("huge"), 0U);
}

// Input the daemon has not read yet is invisible to its latency figures (they start at
// receipt); the status says how far behind the input it is: here 5 000 messages queued before
// it starts reading.
TEST(DaemonHostileInput, AnInputBacklogShowsAsInputQueueDepthInTheStatus) {
  Config config = loopback_config();
  config.status_interval_ms = 100;
  Daemon daemon(config);
  ASSERT_TRUE(daemon.bind().ok());
  zmq::context_t context;
  Subscriber subscriber(context, daemon.output_endpoint(), {});
  Producer producer(context, daemon.input_endpoint());
  protocol::EndOfStreamMessage end;
  end.stream = "nobody";  // each one a cheap unknown_stream rejection
  const std::vector<std::byte> bytes = encoded(end);
  for (int i = 0; i < 5000; ++i) producer.send_bytes(bytes);
  std::this_thread::sleep_for(500ms);  // into the daemon's input queue
  std::thread runner([&] { daemon.run(); });
  std::uint64_t max_depth = 0;
  std::uint64_t last_depth = 1;
  const auto deadline = std::chrono::steady_clock::now() + 10s;
  while ((max_depth < 4000 || last_depth != 0) && std::chrono::steady_clock::now() < deadline) {
    const std::optional<Received> received = subscriber.receive(200ms);
    if (!received || received->topic != protocol::daemon_status_topic) continue;
    const auto* status = std::get_if<protocol::StatusMessage>(&received->message);
    if (status == nullptr || !status->details.contains("input_queue")) continue;
    const nlohmann::json& queue = status->details["input_queue"];
    max_depth = std::max(max_depth, queue["max_depth"].get<std::uint64_t>());
    last_depth = queue["depth"].get<std::uint64_t>();
  }
  daemon.request_stop();
  runner.join();
  EXPECT_GE(max_depth, 4000U);
  EXPECT_EQ(last_depth, 0U) << "drained, the queue is empty again";
  EXPECT_EQ(daemon.counters().rejected.get("unknown_stream"), 5000U);
}

}  // namespace
}  // namespace markerfill::server::test
