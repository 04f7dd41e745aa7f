// markerfill record against a test XPUB socket standing in for markerfilld.
#include <gtest/gtest.h>
#include <sys/resource.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>
#include <random>
#include <thread>
#include <utility>
#include <vector>
#include <zmq.hpp>

#include "markerfill/formats/trial_io.hpp"
#include "markerfill/keys/curve_keys.hpp"
#include "markerfill/protocol/codec.hpp"
#include "record_command.hpp"
#include "stream_support.hpp"
#include "stream_test_support.hpp"

namespace markerfill::clients {
namespace {

using protocol::MarkerState;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

protocol::MetadataMessage metadata_for(const std::string& stream, std::size_t markers,
                                       std::uint32_t version = 3) {
  protocol::MetadataMessage metadata;
  metadata.stream = stream;
  metadata.session_id = 99;
  metadata.metadata_version = version;
  for (std::size_t m = 0; m < markers; ++m)
    metadata.marker_names.push_back("Sub:M" + std::to_string(m));
  metadata.rate_hz = 120.0;
  metadata.source = "test";
  metadata.model_state = protocol::ModelState::ready;
  metadata.model_version = 4;
  return metadata;
}

// A daemon-like output frame with every state represented over the frames.
protocol::FrameMessage output_frame(const std::string& stream, std::uint64_t sequence,
                                    std::size_t markers, bool smoothed, std::mt19937& rng) {
  protocol::FrameMessage frame;
  frame.stream = stream;
  frame.smoothed = smoothed;
  frame.session_id = 99;
  frame.sequence = sequence;
  frame.source_frame = 500 + static_cast<std::int64_t>(sequence);
  frame.capture_time_ns = 1'700'000'000'000'000'000 + static_cast<std::int64_t>(sequence);
  frame.receive_time_ns = frame.capture_time_ns + 10;
  frame.publish_time_ns = frame.capture_time_ns + 20;
  frame.metadata_version = 3;
  std::uniform_real_distribution<double> coordinate(-3000.0, 3000.0);
  std::uniform_real_distribution<float> sigma(0.01f, 5.0f);
  for (std::size_t m = 0; m < markers; ++m) {
    const MarkerState state = static_cast<MarkerState>(1 + (rng() % 6));  // observed..rejected
    const bool has_estimate = state == MarkerState::observed || state == MarkerState::filled_live ||
                              state == MarkerState::filled_smoothed ||
                              (state == MarkerState::input_rejected && rng() % 2 == 0);
    frame.states.push_back(state);
    for (int axis = 0; axis < 3; ++axis) {
      frame.positions_mm.push_back(has_estimate ? coordinate(rng) : kNaN);
    }
    const bool filled = state == MarkerState::filled_live ||
                        state == MarkerState::filled_smoothed ||
                        (state == MarkerState::input_rejected && has_estimate);
    frame.sd_mm.push_back(filled ? sigma(rng) : std::numeric_limits<float>::quiet_NaN());
  }
  return frame;
}

engine::SampleState expected_state(const protocol::FrameMessage& frame, std::size_t m) {
  const bool finite = std::isfinite(frame.positions_mm[3 * m]);
  switch (frame.states[m]) {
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
    case MarkerState::source_filled:
      return finite ? engine::SampleState::filled : engine::SampleState::missing;
    case MarkerState::unset:
      break;
  }
  return engine::SampleState::missing;
}

// Compares a recorded CSV with the frames that were published on the recorded topic.
void expect_recording(const std::filesystem::path& path,
                      const std::vector<protocol::FrameMessage>& frames,
                      const protocol::MetadataMessage& metadata) {
  formats::Result<formats::Trial> read = formats::read_trial(path);
  if (!read.ok()) {
    FAIL() << read.error().message;
  }
  const formats::Trial& trial = read.value();
  EXPECT_EQ(trial.labels, metadata.marker_names);
  ASSERT_EQ(trial.frame_count(), static_cast<std::ptrdiff_t>(frames.size()));
  if (!frames.empty()) {
    EXPECT_EQ(trial.first_frame, frames.front().source_frame);
  }
  // A CSV carries its rate in the time column, which needs two frames.
  if (frames.size() >= 2) {
    EXPECT_NEAR(trial.rate_hz, metadata.rate_hz, 1e-9);
  }
  ASSERT_EQ(trial.states.size(), frames.size() * metadata.marker_names.size());
  ASSERT_EQ(trial.sd.rows(), trial.frame_count());
  const std::size_t markers = metadata.marker_names.size();
  for (std::size_t f = 0; f < frames.size(); ++f) {
    const protocol::FrameMessage& frame = frames[f];
    const auto row = static_cast<std::ptrdiff_t>(f);
    for (std::size_t m = 0; m < markers; ++m) {
      const auto col = static_cast<std::ptrdiff_t>(m);
      ASSERT_EQ(trial.states[f * markers + m], expected_state(frame, m)) << f << "," << m;
      for (std::size_t axis = 0; axis < 3; ++axis) {
        const double sent = frame.positions_mm[3 * m + axis];
        const double written = trial.positions(row, 3 * col + static_cast<std::ptrdiff_t>(axis));
        if (std::isnan(sent)) {
          ASSERT_TRUE(std::isnan(written)) << f << "," << m;
        } else {
          ASSERT_EQ(written, sent) << f << "," << m;
        }
      }
      const double sd = static_cast<double>(frame.sd_mm[m]);
      if (std::isnan(sd)) {
        ASSERT_TRUE(std::isnan(trial.sd(row, col)));
      } else {
        ASSERT_EQ(trial.sd(row, col), sd);
      }
    }
  }
}

struct FakeDaemon {
  zmq::context_t context{1};
  zmq::socket_t xpub{context, zmq::socket_type::xpub};
  std::string endpoint;
  FakeDaemon() {
    xpub.set(zmq::sockopt::linger, 0);
    xpub.set(zmq::sockopt::sndhwm, 0);
    endpoint = testing::bind_loopback(xpub);
  }
};

TEST(StreamRecord, WritesLabelsPositionsStatesAndSdUntilEndOfStream) {
  for (const bool smoothed : {false, true}) {
    SCOPED_TRACE(smoothed ? "smoothed" : "live");
    testing::TempDir dir;
    FakeDaemon daemon;
    RecordArgs args;
    args.endpoint = daemon.endpoint;
    args.stream = "walk";
    args.output = dir.file("walk.csv").string();
    args.topic = smoothed ? "smoothed" : "live";
    args.quiet = true;
    int code = -1;
    std::thread recorder([&] { code = run_record_command(args); });
    ASSERT_TRUE(testing::wait_for_subscription(daemon.xpub, "walk/"));

    std::mt19937 rng(smoothed ? 7 : 8);
    const std::size_t markers = 5;
    const protocol::MetadataMessage metadata = metadata_for("walk", markers);
    std::vector<protocol::FrameMessage> recorded;
    for (std::uint64_t s = 0; s < 40; ++s) {
      // Frames of the other topic, of a stream sharing the prefix, and junk are all ignored.
      protocol::FrameMessage other = output_frame("walk", s, markers, !smoothed, rng);
      testing::publish(daemon.xpub, other);
      protocol::FrameMessage frame = output_frame("walk", s, markers, smoothed, rng);
      testing::publish(daemon.xpub, frame);
      recorded.push_back(frame);
      // The first frames arrive before any metadata: they are kept.
      if (s == 3) testing::publish(daemon.xpub, metadata);
      if (s == 10) {
        testing::publish_raw(daemon.xpub, "walk/live", std::vector<std::byte>(12, std::byte{7}));
      }
    }
    protocol::EndOfStreamMessage end;
    end.stream = "walk";
    end.frame_count = 40;
    end.last_source_frame = recorded.back().source_frame;
    testing::publish(daemon.xpub, end);
    recorder.join();
    ASSERT_EQ(code, 0);
    expect_recording(args.output, recorded, metadata);
  }
}

TEST(StreamRecord, WaitsForMetadataThatArrivesAfterTheLastFrame) {
  testing::TempDir dir;
  FakeDaemon daemon;
  RecordArgs args;
  args.endpoint = daemon.endpoint;
  args.stream = "late";
  args.output = dir.file("late.csv").string();
  args.frames = 6;
  args.quiet = true;
  int code = -1;
  std::thread recorder([&] { code = run_record_command(args); });
  ASSERT_TRUE(testing::wait_for_subscription(daemon.xpub, "late/"));
  std::mt19937 rng(3);
  std::vector<protocol::FrameMessage> recorded;
  for (std::uint64_t s = 0; s < 6; ++s) {
    recorded.push_back(output_frame("late", s, 2, false, rng));
    testing::publish(daemon.xpub, recorded.back());
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  const protocol::MetadataMessage metadata = metadata_for("late", 2);
  testing::publish(daemon.xpub, metadata);
  recorder.join();
  ASSERT_EQ(code, 0);
  expect_recording(args.output, recorded, metadata);
}

// C3D numbers frames from 1: a source counting from 0 is recorded from frame 1, not refused.
TEST(StreamRecord, AC3dOfASourceCountingFromZeroIsNumberedFromOne) {
  testing::TempDir dir;
  FakeDaemon daemon;
  RecordArgs args;
  args.endpoint = daemon.endpoint;
  args.stream = "zero";
  args.output = dir.file("zero.c3d").string();
  args.frames = 5;
  args.quiet = true;
  int code = -1;
  std::thread recorder([&] { code = run_record_command(args); });
  ASSERT_TRUE(testing::wait_for_subscription(daemon.xpub, "zero/"));
  const protocol::MetadataMessage metadata = metadata_for("zero", 3);
  testing::publish(daemon.xpub, metadata);
  std::mt19937 rng(5);
  std::vector<protocol::FrameMessage> sent;
  for (std::uint64_t s = 0; s < 5; ++s) {
    sent.push_back(output_frame("zero", s, 3, false, rng));
    sent.back().source_frame = static_cast<std::int64_t>(s);  // 0, 1, 2, ...
    testing::publish(daemon.xpub, sent.back());
  }
  recorder.join();
  ASSERT_EQ(code, 0);
  formats::Result<formats::Trial> read = formats::read_trial(args.output);
  ASSERT_TRUE(read.ok()) << read.error().message;
  EXPECT_EQ(read.value().first_frame, 1);
  ASSERT_EQ(read.value().frame_count(), 5);
  EXPECT_EQ(read.value().labels, metadata.marker_names);
}

TEST(StreamRecord, FramesOptionStopsAfterN) {
  for (const long n : {1L, 4L, 9L}) {
    testing::TempDir dir;
    FakeDaemon daemon;
    RecordArgs args;
    args.endpoint = daemon.endpoint;
    args.stream = "n";
    args.output = dir.file("n.csv").string();
    args.frames = n;
    args.quiet = true;
    int code = -1;
    std::thread recorder([&] { code = run_record_command(args); });
    ASSERT_TRUE(testing::wait_for_subscription(daemon.xpub, "n/"));
    const protocol::MetadataMessage metadata = metadata_for("n", 3);
    testing::publish(daemon.xpub, metadata);
    std::mt19937 rng(static_cast<unsigned>(n));
    std::vector<protocol::FrameMessage> all;
    for (std::uint64_t s = 0; s < 12; ++s) {
      all.push_back(output_frame("n", s, 3, false, rng));
      testing::publish(daemon.xpub, all.back());
    }
    recorder.join();
    ASSERT_EQ(code, 0);
    expect_recording(args.output, std::vector<protocol::FrameMessage>(all.begin(), all.begin() + n),
                     metadata);
  }
}

// Frames 0..11 with `skip` left out, then an end of stream (or, with eos_by_status, only
// the status the daemon publishes after it, as if the EndOfStream message had been dropped).
struct LossRun {
  int code = -1;
  std::vector<std::string> stderr_lines;
};

LossRun record_with_gaps(const std::vector<std::uint64_t>& skip, bool allow_loss,
                         bool eos_by_status, std::uint64_t last_sequence = 11) {
  testing::TempDir dir;
  FakeDaemon daemon;
  RecordArgs args;
  args.endpoint = daemon.endpoint;
  args.stream = "gap";
  args.output = dir.file("gap.csv").string();
  args.allow_loss = allow_loss;
  args.timeout_ms = 1000;
  LossRun run;
  std::thread recorder([&] {
    run.stderr_lines = testing::stderr_lines_of([&] { run.code = run_record_command(args); });
  });
  EXPECT_TRUE(testing::wait_for_subscription(daemon.xpub, "gap/"));
  testing::publish(daemon.xpub, metadata_for("gap", 2));
  std::mt19937 rng(3);
  for (std::uint64_t s = 0; s < 12; ++s) {
    protocol::FrameMessage frame = output_frame("gap", s, 2, false, rng);
    if (std::find(skip.begin(), skip.end(), s) == skip.end()) testing::publish(daemon.xpub, frame);
  }
  if (eos_by_status) {
    protocol::StatusMessage status;
    status.stream = "gap";
    status.session_id = 99;
    status.time_ns = 1;
    status.details = {{"end_of_stream", {{"frame_count", 12}, {"last_sequence", last_sequence}}}};
    testing::publish(daemon.xpub, status);
  } else {
    protocol::EndOfStreamMessage end;
    end.stream = "gap";
    end.session_id = 99;
    end.frame_count = 12;
    testing::publish(daemon.xpub, end);
  }
  recorder.join();
  return run;
}

bool any_line_has(const std::vector<std::string>& lines, const std::string& text) {
  return std::any_of(lines.begin(), lines.end(),
                     [&](const std::string& l) { return l.find(text) != std::string::npos; });
}

TEST(StreamRecord, LostFramesAreReportedAndExitThreeUnlessAllowed) {
  const LossRun clean = record_with_gaps({}, false, false);
  EXPECT_EQ(clean.code, 0);
  EXPECT_TRUE(any_line_has(clean.stderr_lines, "12 frames of gap/live"));
  EXPECT_TRUE(any_line_has(clean.stderr_lines, "0 lost"));
  EXPECT_TRUE(any_line_has(clean.stderr_lines, "latency capture to receipt p50"));

  const LossRun lossy = record_with_gaps({3, 4, 8}, false, false);
  EXPECT_EQ(lossy.code, 3);
  EXPECT_TRUE(any_line_has(lossy.stderr_lines, "3 lost"));
  EXPECT_TRUE(any_line_has(lossy.stderr_lines, "3 frames of gap/live were lost"));

  const LossRun allowed = record_with_gaps({3, 4, 8}, true, false);
  EXPECT_EQ(allowed.code, 0);
  EXPECT_TRUE(any_line_has(allowed.stderr_lines, "3 lost"));
}

TEST(StreamRecord, EndOfStreamLostOnTheWayIsLearntFromTheStatusWithTheTailLoss) {
  // The last two frames and the EndOfStream never arrive; the status names sequence 11 last.
  const LossRun run = record_with_gaps({10, 11}, false, true);
  EXPECT_EQ(run.code, 3);
  EXPECT_TRUE(any_line_has(run.stderr_lines, "10 frames of gap/live"));
  EXPECT_TRUE(any_line_has(run.stderr_lines, "2 lost"));
  EXPECT_TRUE(any_line_has(run.stderr_lines, "end of stream (from the daemon status)"));
  // A status naming an end before the frames received is an earlier stream's: ignored, so
  // record keeps waiting (here: until its timeout, exit 1).
  EXPECT_EQ(record_with_gaps({}, false, true, 4).code, 1);
}

// Frames first .. first + 11 (without `skip`) and an end of stream, to a recorder that joins
// then; with `ended_at`, a status of the stream's previous run that ended with next_sequence
// `ended_at` goes first.
LossRun record_joining_at(std::uint64_t first, std::optional<std::uint64_t> ended_at,
                          const std::vector<std::uint64_t>& skip = {}) {
  testing::TempDir dir;
  FakeDaemon daemon;
  RecordArgs args;
  args.endpoint = daemon.endpoint;
  args.stream = "late";
  args.output = dir.file("late.csv").string();
  args.timeout_ms = 1000;
  LossRun run;
  std::thread recorder([&] {
    run.stderr_lines = testing::stderr_lines_of([&] { run.code = run_record_command(args); });
  });
  EXPECT_TRUE(testing::wait_for_subscription(daemon.xpub, "late/"));
  if (ended_at) {
    protocol::StatusMessage status;
    status.stream = "late";
    status.session_id = 99;
    status.time_ns = 1;
    status.details = {{"next_sequence", *ended_at},
                      {"end_of_stream", {{"frame_count", 7}, {"last_sequence", *ended_at - 1}}}};
    testing::publish(daemon.xpub, status);
  }
  testing::publish(daemon.xpub, metadata_for("late", 2));
  std::mt19937 rng(8);
  for (std::uint64_t s = first; s < first + 12; ++s) {
    protocol::FrameMessage frame = output_frame("late", s, 2, false, rng);
    if (std::find(skip.begin(), skip.end(), s) == skip.end()) testing::publish(daemon.xpub, frame);
  }
  protocol::EndOfStreamMessage end;
  end.stream = "late";
  end.session_id = 99;
  end.frame_count = 12;
  testing::publish(daemon.xpub, end);
  recorder.join();
  return run;
}

// A recorder started after the stream (its first frame is not the session's sequence 0, nor
// the first of a run whose start it saw) says so at once and in its summary, and counts those
// frames apart from losses: joining late is the user's choice, so it alone is not exit 3.
TEST(StreamRecord, ALateJoinIsReportedApartFromLosses) {
  const LossRun late = record_joining_at(40, std::nullopt);
  EXPECT_EQ(late.code, 0);
  const std::string said =
      "joined late: 40 frames of this session were published before the first one recorded";
  EXPECT_EQ(std::count_if(late.stderr_lines.begin(), late.stderr_lines.end(),
                          [&](const std::string& l) { return l.find(said) != std::string::npos; }),
            2)
      << "at once and in the summary";
  EXPECT_TRUE(any_line_has(late.stderr_lines, "12 frames of late/live"));
  EXPECT_TRUE(any_line_has(late.stderr_lines, "0 lost"));

  const LossRun on_time = record_joining_at(0, std::nullopt);
  EXPECT_EQ(on_time.code, 0);
  EXPECT_FALSE(any_line_has(on_time.stderr_lines, "joined late"));

  // The stream's previous run ended at sequence 99: the new run starts at 100.
  const LossRun next_run = record_joining_at(100, 100);
  EXPECT_EQ(next_run.code, 0);
  EXPECT_FALSE(any_line_has(next_run.stderr_lines, "joined late"));
  const LossRun into_next_run = record_joining_at(103, 100);
  EXPECT_TRUE(any_line_has(into_next_run.stderr_lines, "joined late: 3 frames of this session"));

  // Losses after the first frame are losses still.
  const LossRun late_and_lossy = record_joining_at(40, std::nullopt, {45});
  EXPECT_EQ(late_and_lossy.code, 3);
  EXPECT_TRUE(any_line_has(late_and_lossy.stderr_lines, "1 lost"));
  EXPECT_TRUE(any_line_has(late_and_lossy.stderr_lines, said));
}

TEST(StreamRecord, StatusAndMetadataDoNotResetTheFrameTimeout) {
  testing::TempDir dir;
  FakeDaemon daemon;
  RecordArgs args;
  args.endpoint = daemon.endpoint;
  args.stream = "stall";
  args.output = dir.file("stall.csv").string();
  args.timeout_ms = 400;
  args.quiet = true;
  int code = -1;
  std::atomic<bool> done{false};
  std::thread recorder([&] {
    code = run_record_command(args);
    done = true;
  });
  ASSERT_TRUE(testing::wait_for_subscription(daemon.xpub, "stall/"));
  testing::publish(daemon.xpub, metadata_for("stall", 2));
  std::mt19937 rng(1);
  testing::publish(daemon.xpub, output_frame("stall", 0, 2, false, rng));
  // Status every 50 ms for up to 3 s: the old behaviour (any message resets the timeout)
  // would keep record waiting the whole time.
  const auto start = std::chrono::steady_clock::now();
  protocol::StatusMessage status;
  status.stream = "stall";
  status.time_ns = 1;
  while (!done && std::chrono::steady_clock::now() - start < std::chrono::seconds(3)) {
    testing::publish(daemon.xpub, status);
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  const auto took = std::chrono::steady_clock::now() - start;
  recorder.join();
  EXPECT_LT(took, std::chrono::milliseconds(2000));
  EXPECT_EQ(code, 1);
}

TEST(StreamRecord, SilenceIsExitOneWithOneLine) {
  testing::TempDir dir;
  FakeDaemon daemon;
  RecordArgs args;
  args.endpoint = daemon.endpoint;
  args.stream = "quiet";
  args.output = dir.file("quiet.csv").string();
  args.timeout_ms = 200;
  int code = -1;
  const std::vector<std::string> lines =
      testing::stderr_lines_of([&] { code = run_record_command(args); });
  EXPECT_EQ(code, 1);
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_NE(lines[0].find("no frames"), std::string::npos) << lines[0];
  EXPECT_FALSE(std::filesystem::exists(args.output));
}

TEST(StreamRecord, UsageErrorsAreExitTwo) {
  for (const std::string output : {"x.unknown", "x"}) {
    RecordArgs args;
    args.endpoint = "tcp://127.0.0.1:1";
    args.stream = "s";
    args.output = output;
    int code = -1;
    const std::vector<std::string> lines =
        testing::stderr_lines_of([&] { code = run_record_command(args); });
    EXPECT_EQ(code, 2);
    EXPECT_EQ(lines.size(), 1u);
  }
  // A bad stream name is refused by the command line parser (exit 2 in main).
  CLI::App app;
  RecordArgs args;
  add_record_command(app, args);
  EXPECT_THROW(app.parse(std::vector<std::string>{"x.csv", "--out", "a/b", "--stream",
                                                  "tcp://127.0.0.1:1", "--from", "record"}),
               CLI::ValidationError);
}

// Lines of a text file ("" when it cannot be read).
std::vector<std::string> file_lines(const std::filesystem::path& path) {
  std::vector<std::string> lines;
  std::FILE* file = std::fopen(path.string().c_str(), "r");
  if (file == nullptr) return lines;
  std::string line;
  for (int c = std::fgetc(file); c != EOF; c = std::fgetc(file)) {
    if (c == '\n') {
      lines.push_back(line);
      line.clear();
    } else {
      line += static_cast<char>(c);
    }
  }
  std::fclose(file);
  return lines;
}

// A mistyped path, an unwritable directory or a full disk is found before the take, not after
// it: the output is created and takes a byte before record subscribes.
TEST(StreamRecord, UnwritableOutputFailsAtStartWithOneLine) {
  testing::TempDir dir;
  FakeDaemon daemon;
  std::vector<std::pair<std::string, std::string>> outputs = {
      {dir.file("no_such_dir/take.c3d").string(), "No such file or directory"},
      {dir.file("").string(), ""}};
  if (std::filesystem::exists("/dev/full")) {
    // A name that resolves to a full device, as a full disk would refuse the first write.
    std::filesystem::create_symlink("/dev/full", dir.file("full.trc"));
    outputs.emplace_back(dir.file("full.trc").string(), "not a regular file");
  }
  for (const auto& [output, why] : outputs) {
    RecordArgs args;
    args.endpoint = daemon.endpoint;
    args.stream = "take";
    args.output = output;
    args.timeout_ms = 20000;
    int code = -1;
    const auto start = std::chrono::steady_clock::now();
    const std::vector<std::string> lines =
        testing::stderr_lines_of([&] { code = run_record_command(args); });
    EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(2));
    if (output.back() == '/') {
      EXPECT_EQ(code, 2);  // no file name, so no format
      continue;
    }
    EXPECT_EQ(code, 1);
    ASSERT_EQ(lines.size(), 1U);
    EXPECT_NE(lines[0].find(output), std::string::npos) << lines[0];
    EXPECT_NE(lines[0].find(why), std::string::npos) << lines[0];
  }
  RecordArgs args;
  args.endpoint = daemon.endpoint;
  args.stream = "take";
  args.output = dir.file("take.csv").string();
  args.schedule_out = dir.file("no_such_dir/schedule.json").string();
  // An earlier take under the name stays as it was when nothing is recorded.
  { std::ofstream(args.output) << "earlier take\n"; }
  int code = -1;
  const std::vector<std::string> lines =
      testing::stderr_lines_of([&] { code = run_record_command(args); });
  EXPECT_EQ(code, 1);
  ASSERT_EQ(lines.size(), 1U);
  EXPECT_NE(lines[0].find("cannot write " + args.schedule_out), std::string::npos) << lines[0];
  EXPECT_EQ(file_lines(args.output), std::vector<std::string>{"earlier take"});
  EXPECT_FALSE(std::filesystem::exists(args.output + ".partial"));
}

// What arrived is in the output while the recording goes on, in its own format: the CSV's
// rows at once, and a C3D / TRC reads as the frames so far within a second of the last one
// (its counts are rewritten then), as a crash of record would leave it.
TEST(StreamRecord, FramesAreOnDiskAsTheyArrive) {
  for (const char* extension : {".csv", ".c3d", ".trc"}) {
    SCOPED_TRACE(extension);
    testing::TempDir dir;
    FakeDaemon daemon;
    RecordArgs args;
    args.endpoint = daemon.endpoint;
    args.stream = "disk";
    args.output = dir.file(std::string("disk") + extension).string();
    args.quiet = true;
    int code = -1;
    std::thread recorder([&] { code = run_record_command(args); });
    ASSERT_TRUE(testing::wait_for_subscription(daemon.xpub, "disk/"));
    const protocol::MetadataMessage metadata = metadata_for("disk", 3);
    testing::publish(daemon.xpub, metadata);
    std::mt19937 rng(5);
    std::vector<protocol::FrameMessage> sent;
    for (std::uint64_t s = 0; s < 10; ++s) {
      sent.push_back(output_frame("disk", s, 3, false, rng));
      testing::publish(daemon.xpub, sent.back());
    }
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    std::ptrdiff_t frames_on_disk = -1;
    while (frames_on_disk != 10 && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      formats::Result<formats::Trial> so_far = formats::read_trial(args.output);
      frames_on_disk = so_far.ok() ? so_far->frame_count() : -1;
    }
    EXPECT_EQ(frames_on_disk, 10);
    if (std::string(extension) == ".csv") expect_recording(args.output, sent, metadata);
    protocol::EndOfStreamMessage end;
    end.stream = "disk";
    end.session_id = 99;
    end.frame_count = 10;
    testing::publish(daemon.xpub, end);
    recorder.join();
    EXPECT_EQ(code, 0);
    formats::Result<formats::Trial> read = formats::read_trial(args.output);
    ASSERT_TRUE(read.ok()) << read.error().message;
    EXPECT_EQ(read->frame_count(), 10);
    if (std::string(extension) == ".csv") expect_recording(args.output, sent, metadata);
  }
}

// Restores the process' file size limit (and SIGXFSZ) when it goes.
class FileSizeLimit {
 public:
  explicit FileSizeLimit(rlim_t bytes) {
    getrlimit(RLIMIT_FSIZE, &saved_);
    previous_ = std::signal(SIGXFSZ, SIG_IGN);
    rlimit limit = saved_;
    limit.rlim_cur = bytes;
    setrlimit(RLIMIT_FSIZE, &limit);
  }
  FileSizeLimit(const FileSizeLimit&) = delete;
  FileSizeLimit& operator=(const FileSizeLimit&) = delete;
  ~FileSizeLimit() {
    setrlimit(RLIMIT_FSIZE, &saved_);
    std::signal(SIGXFSZ, previous_);
  }

 private:
  rlimit saved_{};
  void (*previous_)(int) = nullptr;
};

// A disk that fills during the take (here: the file size limit, which fails a write as a full
// disk does) stops record at once with one line, exit 1; the frames written before it stay in
// the output, which reads as a trial of them.
TEST(StreamRecord, AFullDiskStopsTheRecordingAtOnceAndKeepsTheFramesWritten) {
  for (const char* extension : {".trc", ".c3d"}) {
    SCOPED_TRACE(extension);
    testing::TempDir dir;
    FakeDaemon daemon;
    RecordArgs args;
    args.endpoint = daemon.endpoint;
    args.stream = "full";
    args.output = dir.file(std::string("full") + extension).string();
    args.timeout_ms = 20000;
    int code = -1;
    std::vector<std::string> lines;
    std::thread recorder(
        [&] { lines = testing::stderr_lines_of([&] { code = run_record_command(args); }); });
    ASSERT_TRUE(testing::wait_for_subscription(daemon.xpub, "full/"));
    const protocol::MetadataMessage metadata = metadata_for("full", 2);
    testing::publish(daemon.xpub, metadata);
    std::mt19937 rng(2);
    testing::publish(daemon.xpub, output_frame("full", 0, 2, false, rng));
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    std::uintmax_t size = 0;
    while (std::chrono::steady_clock::now() < deadline) {
      std::error_code ec;
      size = std::filesystem::file_size(args.output, ec);
      if (!ec && size > 0) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    ASSERT_GT(size, 0U);
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    size = std::filesystem::file_size(args.output);
    {
      // Room for a few more frames of the 20.
      const FileSizeLimit limit(static_cast<rlim_t>(size + 400));
      for (std::uint64_t s = 1; s <= 20; ++s) {
        testing::publish(daemon.xpub, output_frame("full", s, 2, false, rng));
      }
      recorder.join();
    }
    EXPECT_EQ(code, 1);
    ASSERT_EQ(lines.size(), 1U);
    EXPECT_NE(lines[0].find("File too large"), std::string::npos) << lines[0];
    EXPECT_NE(lines[0].find(args.output), std::string::npos) << lines[0];
    formats::Result<formats::Trial> read = formats::read_trial(args.output);
    ASSERT_TRUE(read.ok()) << read.error().message;
    EXPECT_GT(read->frame_count(), 1);
    EXPECT_LT(read->frame_count(), 21);
    EXPECT_NE(lines[0].find(" " + std::to_string(read->frame_count()) + " frames"),
              std::string::npos)
        << lines[0];
  }
}

// Frames lost across a model refit take the refit's metadata with them; the daemon republishes
// only its newest version. The frames of the version in between follow the same marker set
// (the newest metadata's model range says so): record keeps them and exits 3 at once.
TEST(StreamRecord, LossAcrossARefitKeepsTheFramesAndExitsThreeAtOnce) {
  testing::TempDir dir;
  FakeDaemon daemon;
  RecordArgs args;
  args.endpoint = daemon.endpoint;
  args.stream = "refit";
  args.output = dir.file("refit.csv").string();
  args.timeout_ms = 20000;
  int code = -1;
  std::vector<std::string> lines;
  std::thread recorder(
      [&] { lines = testing::stderr_lines_of([&] { code = run_record_command(args); }); });
  ASSERT_TRUE(testing::wait_for_subscription(daemon.xpub, "refit/"));
  // One marker set from version 5 (model 0) on: versions 7 .. 9 are models 2 .. 4.
  const auto metadata_of_model = [](std::uint32_t model) {
    protocol::MetadataMessage m = metadata_for("refit", 2, 5 + model);
    m.model_version = model;
    return m;
  };
  testing::publish(daemon.xpub, metadata_of_model(2));
  std::mt19937 rng(6);
  std::vector<protocol::FrameMessage> received;
  for (std::uint64_t s = 0; s < 20; ++s) {
    protocol::FrameMessage frame = output_frame("refit", s, 2, false, rng);
    frame.metadata_version = s < 5 ? 7 : (s < 15 ? 8 : 9);
    if (s >= 5 && s < 8) continue;  // lost, and with them version 8's metadata
    if (s == 15) testing::publish(daemon.xpub, metadata_of_model(4));
    testing::publish(daemon.xpub, frame);
    received.push_back(frame);
  }
  protocol::EndOfStreamMessage end;
  end.stream = "refit";
  end.session_id = 99;
  end.frame_count = 20;
  const auto start = std::chrono::steady_clock::now();
  testing::publish(daemon.xpub, end);
  recorder.join();
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(5));
  EXPECT_EQ(code, 3);
  EXPECT_TRUE(any_line_has(lines, "3 frames of refit/live were lost")) << lines[0];
  EXPECT_FALSE(any_line_has(lines, "another marker set"));
  expect_recording(args.output, received, metadata_of_model(4));

  // A later marker set's metadata (its models start after the frame's version) says nothing
  // about the frame: it is not labelled with it.
  testing::TempDir dir2;
  args.output = dir2.file("other.csv").string();
  args.timeout_ms = 600;
  code = -1;
  std::thread second(
      [&] { lines = testing::stderr_lines_of([&] { code = run_record_command(args); }); });
  ASSERT_TRUE(testing::wait_for_subscription(daemon.xpub, "refit/"));
  testing::publish(daemon.xpub, metadata_of_model(2));  // version 7
  for (std::uint64_t s = 0; s < 3; ++s) {
    protocol::FrameMessage frame = output_frame("refit", s, 2, false, rng);
    frame.metadata_version = s == 0 ? 7 : 8;  // 8: a new marker set's first model
    testing::publish(daemon.xpub, frame);
  }
  protocol::MetadataMessage other = metadata_for("refit", 3, 9);
  other.model_version = 1;  // versions 8 .. 9
  testing::publish(daemon.xpub, other);
  testing::publish(daemon.xpub, end);
  second.join();
  EXPECT_EQ(code, 0);
  EXPECT_TRUE(any_line_has(lines, "2 frames with another marker set dropped"));
}

// A schedule with a hole (statuses that skipped a model version) cannot reproduce the run:
// record says which versions are missing and exits 1; a complete one is written whole.
TEST(StreamRecord, AnIncompleteModelScheduleIsExitOneNamingTheVersions) {
  for (const bool complete : {true, false}) {
    testing::TempDir dir;
    FakeDaemon daemon;
    RecordArgs args;
    args.endpoint = daemon.endpoint;
    args.stream = "sched";
    args.output = dir.file("sched.csv").string();
    args.schedule_out = dir.file("schedule.json").string();
    args.frames = 3;
    int code = -1;
    std::vector<std::string> lines;
    std::thread recorder(
        [&] { lines = testing::stderr_lines_of([&] { code = run_record_command(args); }); });
    ASSERT_TRUE(testing::wait_for_subscription(daemon.xpub, "sched/"));
    testing::publish(daemon.xpub, metadata_for("sched", 2));
    std::mt19937 rng(8);
    testing::publish(daemon.xpub, output_frame("sched", 0, 2, false, rng));
    const auto status_with = [](std::vector<std::uint32_t> versions) {
      protocol::StatusMessage status;
      status.stream = "sched";
      status.session_id = 99;
      status.time_ns = 1;
      nlohmann::json spans = nlohmann::json::array();
      for (std::uint32_t v : versions) {
        spans.push_back({{"version", v}, {"first_frame", 10 * v}, {"snapshot_frame", 10 * v - 5}});
      }
      status.details = {{"late_swaps", 1}, {"model", {{"schedule", spans}}}};
      return status;
    };
    testing::publish(daemon.xpub, status_with({1, 2, 3}));
    testing::publish(daemon.xpub, status_with(complete ? std::vector<std::uint32_t>{3, 4, 5, 6}
                                                       : std::vector<std::uint32_t>{5, 6}));
    testing::publish(daemon.xpub, output_frame("sched", 1, 2, false, rng));
    testing::publish(daemon.xpub, output_frame("sched", 2, 2, false, rng));
    recorder.join();
    std::string text;
    for (const std::string& line : file_lines(args.schedule_out)) text += line;
    const nlohmann::json written = nlohmann::json::parse(text, nullptr, false);
    ASSERT_TRUE(written.is_object());
    EXPECT_EQ(written["schedule"].size(), complete ? 6U : 5U);
    if (complete) {
      EXPECT_EQ(code, 0);
    } else {
      EXPECT_EQ(code, 1);
      EXPECT_TRUE(any_line_has(lines, "incomplete (versions 4 never reported)"));
    }
  }
}

// A CURVE client the daemon refuses hears nothing, like one of a silent daemon: the timeout
// line says authentication may be the cause (and only with CURVE).
TEST(StreamRecord, SilenceUnderCurveNamesAuthenticationAsAPossibleCause) {
  if (!keys::curve_available()) GTEST_SKIP() << "libzmq without CURVE";
  testing::TempDir dir;
  FakeDaemon daemon;  // plain: the CURVE handshake never completes
  const std::string server = dir.file("srv").string();
  const std::string client = dir.file("cli").string();
  for (const std::string& name : {server, client}) {
    const Expected<keys::CurveKeyPair, Error> pair = keys::generate_key_pair();
    ASSERT_TRUE(pair.ok());
    ASSERT_TRUE(keys::write_key_pair(name, *pair, false).ok());
  }
  for (const bool curve : {false, true}) {
    RecordArgs args;
    args.endpoint = daemon.endpoint;
    args.stream = "auth";
    args.output = dir.file("auth.csv").string();
    args.timeout_ms = 300;
    if (curve) args.curve = {server + ".pub", client + ".key"};
    int code = -1;
    const std::vector<std::string> lines =
        testing::stderr_lines_of([&] { code = run_record_command(args); });
    EXPECT_EQ(code, 1);
    ASSERT_EQ(lines.size(), 1U);
    EXPECT_NE(lines[0].find("no frames"), std::string::npos) << lines[0];
    EXPECT_EQ(lines[0].find("authentication") != std::string::npos, curve) << lines[0];
  }
  EXPECT_EQ(curve_silence_hint({}), "");
}

// A daemon restart: the new session's sequences start at 0 again; what it cost is the new
// session's first sequence or the producer's source frames skipped, whichever is more.
TEST(StreamRecord, SessionChangeIsCountedAsLoss) {
  SequenceTracker tracker;
  EXPECT_EQ(tracker.observe(7, 0, 1), 0U);
  EXPECT_EQ(tracker.observe(7, 1, 2), 0U);
  EXPECT_EQ(tracker.observe(7, 3, 4), 1U);  // a gap
  EXPECT_EQ(tracker.observe(8, 0, 9), 4U);  // restart: source 5..8 never arrived
  EXPECT_EQ(tracker.observe(8, 1, 10), 0U);
  EXPECT_EQ(tracker.observe(9, 12, 11), 12U);           // joined the new session late: its 0..11
  EXPECT_EQ(tracker.observe(10, 0, 1), 0U);             // a looping producer: the source went back
  EXPECT_EQ(tracker.observe(11, 2, std::nullopt), 2U);  // no source frame: the sequence
  EXPECT_EQ(tracker.lost(), 1U + 4U + 12U + 0U + 2U);
  ASSERT_EQ(tracker.session_changes().size(), 4U);
  const SessionChange& first = tracker.session_changes()[0];
  EXPECT_EQ(first.from_session, 7U);
  EXPECT_EQ(first.to_session, 8U);
  EXPECT_EQ(first.first_sequence, 0U);
  EXPECT_EQ(first.last_source_frame, 4);
  EXPECT_EQ(first.first_source_frame, 9);
  EXPECT_EQ(first.lost, 4U);
  const std::string text = describe_session_changes(tracker.session_changes());
  EXPECT_NE(text.find("daemon session changed 4 times"), std::string::npos) << text;
  EXPECT_NE(text.find("0000000000000007 -> 0000000000000008 at sequence 0, source frame 4 -> 9, "
                      "4 frames lost"),
            std::string::npos)
      << text;
  EXPECT_EQ(describe_session_changes({}), "");
}

// The one SUB set-up of record, tail, bridge osc and replay's watch: subscribed to exactly its
// prefixes, and every failure one line.
TEST(StreamRecord, OpenSubscriberSubscribesItsPrefixesAndFailsWithOneLine) {
  FakeDaemon daemon;
  zmq::context_t context(1);
  Expected<zmq::socket_t, Error> opened =
      open_subscriber(context, daemon.endpoint, {}, {"a/live", "b/"}, SubscriberQueue::unbounded);
  ASSERT_TRUE(opened.ok());
  ASSERT_TRUE(testing::wait_for_subscription(daemon.xpub, "a/live"));
  ASSERT_TRUE(testing::wait_for_subscription(daemon.xpub, "b/"));
  for (const char* topic : {"c/live", "a/smoothed", "b/meta", "a/live"}) {
    testing::publish_raw(daemon.xpub, topic, std::vector<std::byte>(3, std::byte{1}));
  }
  std::vector<std::string> topics;
  PublishedMessage message;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(2);
  while (receive_published(*opened, deadline, message) == ReceiveOutcome::message) {
    topics.push_back(message.topic);
  }
  EXPECT_EQ(topics, (std::vector<std::string>{"b/meta", "a/live"}));

  const auto error_of = [&](const std::string& endpoint, const CurveClientArgs& curve,
                            const std::string& action) {
    Expected<zmq::socket_t, Error> failed =
        action.empty()
            ? open_subscriber(context, endpoint, curve, {""}, SubscriberQueue::bounded)
            : open_subscriber(context, endpoint, curve, {""}, SubscriberQueue::bounded, action);
    return failed ? std::string("opened") : failed.error().message;
  };
  EXPECT_EQ(error_of("nowhere", {}, "").rfind("cannot connect to 'nowhere': ", 0), 0U);
  EXPECT_EQ(error_of("nowhere", {}, "watch").rfind("cannot watch 'nowhere': ", 0), 0U);
  EXPECT_EQ(error_of(daemon.endpoint, {"srv.pub", ""}, ""),
            "--curve-server and --curve-key go together");
  for (const std::string& text : {error_of("nowhere", {}, ""), error_of("x", {"a", ""}, "")}) {
    EXPECT_EQ(text.find('\n'), std::string::npos) << text;
  }
}

TEST(StreamRecord, WireStateMapping) {
  using engine::SampleState;
  EXPECT_EQ(sample_state_from_wire(MarkerState::observed, true), SampleState::observed);
  EXPECT_EQ(sample_state_from_wire(MarkerState::filled_live, true), SampleState::filled);
  EXPECT_EQ(sample_state_from_wire(MarkerState::filled_smoothed, true), SampleState::filled);
  EXPECT_EQ(sample_state_from_wire(MarkerState::unfillable, false), SampleState::unfillable);
  EXPECT_EQ(sample_state_from_wire(MarkerState::missing, false), SampleState::missing);
  EXPECT_EQ(sample_state_from_wire(MarkerState::input_rejected, true), SampleState::filled);
  EXPECT_EQ(sample_state_from_wire(MarkerState::input_rejected, false), SampleState::missing);
  EXPECT_EQ(sample_state_from_wire(MarkerState::source_filled, true), SampleState::filled);
  EXPECT_EQ(sample_state_from_wire(MarkerState::source_filled, false), SampleState::missing);
  EXPECT_EQ(sample_state_from_wire(MarkerState::unset, true), SampleState::observed);
  EXPECT_EQ(sample_state_from_wire(MarkerState::unset, false), SampleState::missing);
}

}  // namespace
}  // namespace markerfill::clients
