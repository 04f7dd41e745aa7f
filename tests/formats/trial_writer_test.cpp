#include "markerfill/formats/trial_writer.hpp"

#include <gtest/gtest.h>
#include <sys/resource.h>

#include <csignal>
#include <cstdint>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "markerfill/formats/trial_io.hpp"
#include "test_support.hpp"

namespace markerfill::formats {
namespace {

using testing::file_bytes;
using testing::matrices_match;
using testing::random_trial;
using testing::RandomTrialSpec;
using testing::TempDir;

// Frames [begin, begin + n) of `trial`, with its layout.
Trial slice(const Trial& trial, std::ptrdiff_t begin, std::ptrdiff_t n) {
  Trial part = trial;
  part.positions = trial.positions.middleRows(begin, n);
  const std::ptrdiff_t markers = trial.marker_count();
  const auto first = static_cast<std::ptrdiff_t>(begin * markers);
  if (!trial.states.empty()) {
    part.states.assign(trial.states.begin() + first, trial.states.begin() + first + n * markers);
  }
  if (!trial.predictors.empty()) {
    part.predictors.assign(trial.predictors.begin() + first,
                           trial.predictors.begin() + first + n * markers);
  }
  if (trial.sd.size() != 0) part.sd = trial.sd.middleRows(begin, n);
  if (trial.residuals.size() != 0) part.residuals = trial.residuals.middleRows(begin, n);
  return part;
}

// Streams `trial` to `path` in batches of 1..max_batch frames.
void stream(const Trial& trial, const std::filesystem::path& path, std::mt19937_64& rng,
            std::ptrdiff_t max_batch) {
  Result<TrialWriter> created = TrialWriter::create(path);
  ASSERT_TRUE(created.ok()) << created.error().message;
  TrialWriter writer = std::move(created).value();
  const std::ptrdiff_t frames = trial.frame_count();
  ASSERT_TRUE(writer.start(slice(trial, 0, std::min<std::ptrdiff_t>(frames, 1))).ok());
  for (std::ptrdiff_t begin = 0; begin < frames;) {
    const std::ptrdiff_t n = std::min<std::ptrdiff_t>(
        frames - begin,
        1 + static_cast<std::ptrdiff_t>(rng() % static_cast<std::uint64_t>(max_batch)));
    const Result<void> appended = writer.append(slice(trial, begin, n));
    ASSERT_TRUE(appended.ok()) << appended.error().message;
    begin += n;
  }
  const Result<void> finished = writer.finish();
  ASSERT_TRUE(finished.ok()) << finished.error().message;
  EXPECT_EQ(writer.frames_written(), frames);
}

// What a file written as its frames arrive reads back as: the trial write_trial writes of the
// whole, in every format (markerfill CSV byte for byte).
TEST(TrialWriter, ReadsBackAsTheWholeTrialWritten) {
  std::mt19937_64 rng(19);
  TempDir dir;
  for (const char* extension : {".csv", ".trc", ".c3d", ".tsv"}) {
    for (int round = 0; round < 6; ++round) {
      RandomTrialSpec spec;
      spec.frames = 1 + static_cast<std::ptrdiff_t>(rng() % 300);
      spec.markers = 1 + static_cast<std::ptrdiff_t>(rng() % 7);
      spec.states = true;
      spec.sd = std::string(extension) == ".csv";
      Trial trial = random_trial(rng, spec);
      for (engine::SampleState& s : trial.states) {
        // States a wire frame can carry (coasted is written as filled).
        if (s == engine::SampleState::coasted) s = engine::SampleState::filled;
      }
      const std::filesystem::path whole = dir.path() / ("whole" + std::string(extension));
      const std::filesystem::path streamed = dir.path() / ("streamed" + std::string(extension));
      ASSERT_TRUE(write_trial(whole, trial).ok()) << extension;
      stream(trial, streamed, rng, 40);
      if (std::string(extension) == ".csv") {
        EXPECT_EQ(file_bytes(streamed), file_bytes(whole)) << "round " << round;
      }
      Result<Trial> a = read_trial(whole);
      Result<Trial> b = read_trial(streamed);
      ASSERT_TRUE(a.ok()) << a.error().message;
      ASSERT_TRUE(b.ok()) << extension << " round " << round << ": " << b.error().message;
      EXPECT_EQ(b.value().labels, a.value().labels) << extension;
      EXPECT_EQ(b.value().first_frame, a.value().first_frame) << extension;
      EXPECT_EQ(b.value().rate_hz, a.value().rate_hz) << extension;
      EXPECT_EQ(b.value().units, a.value().units) << extension;
      EXPECT_TRUE(matrices_match(b.value().positions, a.value().positions)) << extension;
      EXPECT_EQ(b.value().states, a.value().states) << extension;
    }
  }
}

// The frame at index f of the long recording: a function of f, so that the test holds no
// recording of its own either.
double coordinate(std::int64_t f, std::ptrdiff_t c) {
  return static_cast<double>((f * 7 + c * 13) % 2000) + 0.25 * static_cast<double>(c + 1);
}

// 100 000 frames through the streaming API: every batch is on disk when append returns and
// the writer holds no more than a batch's encoding, whatever the length; the file reads back
// whole (past the C3D's 16-bit frame count and the TRC's usual widths).
TEST(TrialWriter, WritesALongRecordingWithABoundedBuffer) {
  constexpr std::int64_t kFrames = 100'000;
  constexpr std::ptrdiff_t kBatch = 50;
  constexpr std::ptrdiff_t kMarkers = 4;
  TempDir dir;
  for (const char* extension : {".c3d", ".trc", ".csv"}) {
    const std::filesystem::path path = dir.path() / ("long" + std::string(extension));
    Result<TrialWriter> created = TrialWriter::create(path);
    ASSERT_TRUE(created.ok()) << created.error().message;
    TrialWriter writer = std::move(created).value();
    Trial rows;
    rows.labels = {"A", "B", "C", "D"};
    rows.rate_hz = 200.0;
    rows.units = "mm";
    rows.first_frame = 1;
    rows.positions.resize(kBatch, 3 * kMarkers);
    std::size_t largest_buffer = 0;
    for (std::int64_t begin = 0; begin < kFrames; begin += kBatch) {
      for (std::ptrdiff_t f = 0; f < kBatch; ++f) {
        for (std::ptrdiff_t c = 0; c < 3 * kMarkers; ++c) {
          rows.positions(f, c) = coordinate(begin + f, c);
        }
      }
      if (!writer.started()) {
        ASSERT_TRUE(writer.start(rows).ok());
      }
      const Result<void> appended = writer.append(rows);
      ASSERT_TRUE(appended.ok()) << appended.error().message;
      ASSERT_EQ(std::filesystem::file_size(path), writer.bytes_written()) << extension;
      largest_buffer = std::max(largest_buffer, writer.buffer_capacity());
    }
    // One batch encodes to 3.2 kB (C3D) to 5 kB (text), the whole to 6.4 MB or more.
    EXPECT_LE(largest_buffer, std::size_t{64} << 10) << extension;
    EXPECT_GE(writer.bytes_written(), std::uint64_t{6'000'000}) << extension;
    ASSERT_TRUE(writer.finish().ok()) << extension;

    Result<Trial> read = read_trial(path);
    ASSERT_TRUE(read.ok()) << read.error().message;
    const Trial& back = read.value();
    ASSERT_EQ(back.frame_count(), kFrames) << extension;
    EXPECT_EQ(back.first_frame, 1) << extension;
    for (std::int64_t f :
         {std::int64_t{0}, std::int64_t{32767}, std::int64_t{65536}, kFrames - 1}) {
      for (std::ptrdiff_t c = 0; c < 3 * kMarkers; ++c) {
        EXPECT_EQ(back.positions(f, c), coordinate(f, c)) << extension << " frame " << f;
      }
    }
  }
}

// A recording of no frames is a file of the marker set with 0 frames.
TEST(TrialWriter, AnEmptyRecordingReadsAsNoFrames) {
  TempDir dir;
  for (const char* extension : {".c3d", ".trc", ".csv", ".tsv"}) {
    const std::filesystem::path path = dir.path() / ("empty" + std::string(extension));
    Result<TrialWriter> created = TrialWriter::create(path);
    ASSERT_TRUE(created.ok()) << created.error().message;
    Trial layout;
    layout.labels = {"A", "B"};
    layout.rate_hz = 100.0;
    layout.units = "mm";
    layout.positions.resize(0, 6);
    ASSERT_TRUE(created.value().start(layout).ok()) << extension;
    ASSERT_TRUE(created.value().finish().ok()) << extension;
    Result<Trial> read = read_trial(path);
    ASSERT_TRUE(read.ok()) << read.error().message;
    EXPECT_EQ(read.value().frame_count(), 0) << extension;
    EXPECT_EQ(read.value().labels, layout.labels) << extension;
  }
}

// An output that cannot be written is refused when it is created, before anything is recorded.
TEST(TrialWriter, RefusesAnUnwritableOutputAtCreation) {
  TempDir dir;
  const Result<TrialWriter> missing_dir = TrialWriter::create(dir.path() / "no" / "take.c3d");
  ASSERT_FALSE(missing_dir.ok());
  EXPECT_NE(missing_dir.error().message.find("cannot create"), std::string::npos);
  const Result<TrialWriter> directory = TrialWriter::create(dir.path());
  EXPECT_FALSE(directory.ok());
  std::filesystem::create_directory(dir.path() / "d.csv");
  const Result<TrialWriter> directory_named = TrialWriter::create(dir.path() / "d.csv");
  ASSERT_FALSE(directory_named.ok());
  EXPECT_NE(directory_named.error().message.find("directory"), std::string::npos);
  const Result<TrialWriter> unknown = TrialWriter::create(dir.path() / "take.xyz");
  EXPECT_FALSE(unknown.ok());
  if (std::filesystem::exists("/dev/full")) {
    const Result<TrialWriter> full = TrialWriter::create("/dev/full");
    EXPECT_FALSE(full.ok());
  }
  // An existing file stays as it was until the recording starts (and when it never does).
  const std::filesystem::path old = dir.path() / "old.trc";
  { std::ofstream(old) << "something"; }
  {
    Result<TrialWriter> unused = TrialWriter::create(old);
    ASSERT_TRUE(unused.ok()) << unused.error().message;
    EXPECT_EQ(std::filesystem::file_size(old), 9U);
  }
  EXPECT_EQ(std::filesystem::file_size(old), 9U);
  EXPECT_FALSE(std::filesystem::exists(dir.path() / "old.trc.partial"));
  Result<TrialWriter> replaced = TrialWriter::create(old);
  ASSERT_TRUE(replaced.ok()) << replaced.error().message;
  Trial layout;
  layout.labels = {"A"};
  layout.rate_hz = 100.0;
  layout.units = "mm";
  layout.positions.resize(0, 3);
  ASSERT_TRUE(replaced.value().start(layout).ok());
  EXPECT_NE(std::filesystem::file_size(old), 9U);
  EXPECT_FALSE(std::filesystem::exists(dir.path() / "old.trc.partial"));
}

// Restores the file size limit (and SIGXFSZ) of the process when it goes.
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

// A write that fails part way (here: past the file size limit, as on a full disk) leaves the
// frames written whole, and the file says how many it has.
TEST(TrialWriter, AFailedWriteKeepsTheWholeFramesBeforeIt) {
  std::mt19937_64 rng(5);
  TempDir dir;
  for (const char* extension : {".c3d", ".trc", ".csv"}) {
    RandomTrialSpec spec;
    spec.frames = 400;
    spec.markers = 5;
    Trial trial = random_trial(rng, spec);
    trial.units = "mm";
    const std::filesystem::path path = dir.path() / ("cut" + std::string(extension));
    Result<TrialWriter> created = TrialWriter::create(path);
    ASSERT_TRUE(created.ok()) << created.error().message;
    TrialWriter writer = std::move(created).value();
    ASSERT_TRUE(writer.start(slice(trial, 0, 1)).ok());
    Result<void> failure;
    {
      // Room for the header and about 150 of the 400 frames.
      const std::uint64_t per_frame_guess = std::string(extension) == ".c3d" ? 80 : 120;
      const FileSizeLimit limit(
          static_cast<rlim_t>(writer.bytes_written() + 150 * per_frame_guess));
      for (std::ptrdiff_t f = 0; f < spec.frames && failure.ok(); f += 3) {
        failure = writer.append(slice(trial, f, std::min<std::ptrdiff_t>(3, spec.frames - f)));
      }
    }
    ASSERT_FALSE(failure.ok()) << extension;
    const std::int64_t kept = writer.frames_written();
    EXPECT_GT(kept, 0) << extension;
    EXPECT_LT(kept, spec.frames) << extension;
    EXPECT_NE(failure.error().message.find(std::to_string(kept) + " frames"), std::string::npos)
        << failure.error().message;
    EXPECT_FALSE(writer.append(slice(trial, 0, 1)).ok()) << "takes nothing after a failure";
    EXPECT_EQ(std::filesystem::file_size(path), writer.bytes_written());

    Result<Trial> read = read_trial(path);
    ASSERT_TRUE(read.ok()) << extension << ": " << read.error().message;
    ASSERT_EQ(read.value().frame_count(), kept) << extension;
    const Trial expected = slice(trial, 0, static_cast<std::ptrdiff_t>(kept));
    EXPECT_TRUE(matrices_match(read.value().positions, expected.positions,
                               std::string(extension) == ".c3d" ? 1e-6 : 0.0))
        << extension;
  }
}

}  // namespace
}  // namespace markerfill::formats
