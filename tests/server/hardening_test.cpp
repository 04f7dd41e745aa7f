// Property and unit tests of the hardening policies: sequence numbers, input plausibility,
// admission control, endpoint validation and config checks.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <numeric>
#include <random>
#include <vector>

#include "markerfill/formats/trial_io.hpp"
#include "markerfill/server/admission_control.hpp"
#include "markerfill/server/config.hpp"
#include "markerfill/server/endpoint.hpp"
#include "markerfill/server/input_plausibility.hpp"
#include "markerfill/server/sequence_tracker.hpp"

namespace markerfill::server {
namespace {

// ---- SequenceTracker -------------------------------------------------------------------

TEST(SequenceTracker, InOrderFromAnyStartAcceptsEverythingAndCountsNothing) {
  std::mt19937_64 rng(1);
  for (int trial = 0; trial < 200; ++trial) {
    SequenceTracker tracker;
    const std::uint64_t start = rng() >> (rng() % 64);
    const int n = 1 + static_cast<int>(rng() % 300);
    for (int i = 0; i < n; ++i) {
      const std::uint64_t s = start + static_cast<std::uint64_t>(i);
      if (s < start) break;  // wrapped past UINT64_MAX
      EXPECT_TRUE(accepted(tracker.observe(s)));
    }
    const SequenceCounters& c = tracker.counters();
    EXPECT_EQ(c.gaps + c.frames_lost + c.duplicates + c.reordered + c.restarts, 0U);
  }
}

TEST(SequenceTracker, ReorderWithinTheWindowLosesNothingAndDropsOnlyTheLateOnes) {
  // Law: every sequence 0..n-1 delivered once, each displaced by at most W places; then
  // accepted + reordered = n, nothing counted lost, duplicate or restarted.
  std::mt19937_64 rng(2);
  for (int trial = 0; trial < 500; ++trial) {
    const std::size_t window = 1 + rng() % SequenceTracker::default_reorder_window;
    const std::size_t n = 10 + rng() % 400;
    std::vector<std::uint64_t> order(n);
    std::iota(order.begin(), order.end(), std::uint64_t{100});
    // Shuffle inside disjoint blocks of window + 1: displacement ≤ window.
    for (std::size_t b = 0; b < n; b += window + 1) {
      std::shuffle(order.begin() + static_cast<std::ptrdiff_t>(b),
                   order.begin() + static_cast<std::ptrdiff_t>(std::min(n, b + window + 1)), rng);
    }
    // The first frame defines the start; put the smallest first.
    std::iter_swap(
        order.begin(),
        std::min_element(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(window + 1)));
    SequenceTracker tracker;
    std::size_t accepted_count = 0;
    for (std::uint64_t s : order) accepted_count += accepted(tracker.observe(s)) ? 1 : 0;
    const SequenceCounters& c = tracker.counters();
    EXPECT_EQ(accepted_count + c.reordered, n);
    EXPECT_EQ(c.frames_lost, 0U) << "window " << window;
    EXPECT_EQ(c.duplicates, 0U);
    EXPECT_EQ(c.restarts, 0U);
  }
}

TEST(SequenceTracker, OneFrameReorderIsCountedOnceAsReorderedNotAsLostAndDuplicate) {
  SequenceTracker tracker;
  for (std::uint64_t s : {0, 1, 3, 2, 4, 5}) (void)tracker.observe(s);
  EXPECT_EQ(tracker.counters().reordered, 1U);
  EXPECT_EQ(tracker.counters().frames_lost, 0U);
  EXPECT_EQ(tracker.counters().duplicates, 0U);
}

TEST(SequenceTracker, NoSingleFrameCanPoisonTheStream) {
  // Law: whatever history, one outlier sequence, then the producer continues: every frame of
  // the continuation after its first is accepted in order, and counters stay small.
  std::mt19937_64 rng(3);
  for (int trial = 0; trial < 500; ++trial) {
    SequenceTracker tracker;
    std::uint64_t s = rng() % 1000;
    for (int i = 0; i < 50; ++i) (void)tracker.observe(s++);
    const std::uint64_t outliers[] = {
        std::uint64_t{1} << 62, std::numeric_limits<std::uint64_t>::max(), rng(), s + 10'001, 0};
    (void)tracker.observe(outliers[trial % 5]);
    const std::uint64_t resume = s + 1 + rng() % 3;  // the producer goes on (maybe a gap)
    const SequenceVerdict first = tracker.observe(resume);
    EXPECT_TRUE(accepted(first)) << to_string(first);
    for (std::uint64_t k = 1; k <= 100; ++k) {
      EXPECT_EQ(tracker.observe(resume + k), SequenceVerdict::in_order);
    }
    EXPECT_LT(tracker.counters().frames_lost, 10U);
  }
}

// One stray frame far ahead (within the forward window) is not thousands of lost frames: the
// next frame goes back to the run and nothing is counted lost. A real long gap (the run goes
// on from the jump) is counted, once the next frame confirms it.
TEST(SequenceTracker, AStrayFrameFarAheadAddsNothingToFramesLostARealGapDoes) {
  SequenceTracker stray;
  for (std::uint64_t s = 0; s < 100; ++s) EXPECT_TRUE(accepted(stray.observe(s)));
  EXPECT_TRUE(accepted(stray.observe(9'100)));
  for (std::uint64_t s = 100; s < 200; ++s) {
    EXPECT_EQ(stray.observe(s), SequenceVerdict::in_order) << s;
  }
  EXPECT_EQ(stray.counters().frames_lost, 0U);
  EXPECT_EQ(stray.counters().gaps, 0U);
  EXPECT_EQ(stray.counters().restarts, 0U);

  SequenceTracker real;
  for (std::uint64_t s = 0; s < 100; ++s) (void)real.observe(s);
  EXPECT_EQ(real.observe(9'100), SequenceVerdict::gap);
  EXPECT_EQ(real.counters().frames_lost, 0U);  // not yet known
  EXPECT_EQ(real.observe(9'101), SequenceVerdict::in_order);
  EXPECT_EQ(real.counters().frames_lost, 9'000U);
  EXPECT_EQ(real.counters().gaps, 1U);
  // Short gaps count at once.
  EXPECT_EQ(real.observe(9'110), SequenceVerdict::gap);
  EXPECT_EQ(real.counters().frames_lost, 9'008U);
}

TEST(SequenceTracker, CountersNeverWrap) {
  // Law: for random sequences, each counter is monotone except frames_lost, which only goes
  // down by one per reordered frame, and it never exceeds gaps × forward window.
  std::mt19937_64 rng(4);
  SequenceTracker tracker;
  SequenceCounters previous;
  for (int i = 0; i < 100000; ++i) {
    const std::uint64_t s = (i % 3 == 0) ? rng() : (rng() % 20000);
    (void)tracker.observe(s);
    const SequenceCounters& c = tracker.counters();
    ASSERT_GE(c.gaps, previous.gaps);
    ASSERT_GE(c.duplicates, previous.duplicates);
    ASSERT_GE(c.restarts, previous.restarts);
    ASSERT_GE(c.reordered, previous.reordered);
    ASSERT_GE(c.frames_lost + (c.reordered - previous.reordered), previous.frames_lost);
    ASSERT_LE(c.frames_lost, c.gaps * tracker.forward_window());
    previous = c;
  }
}

TEST(SequenceTracker, RestartAtZeroAndOutOfWindowJumpsAreRestarts) {
  SequenceTracker tracker;
  for (std::uint64_t s : {0, 1, 2, 3}) (void)tracker.observe(s);
  EXPECT_EQ(tracker.observe(0), SequenceVerdict::restart);
  EXPECT_EQ(tracker.observe(1), SequenceVerdict::in_order);
  EXPECT_EQ(tracker.observe(1), SequenceVerdict::duplicate);
  EXPECT_EQ(tracker.observe(5), SequenceVerdict::gap);
  EXPECT_EQ(tracker.counters().frames_lost, 3U);
  EXPECT_EQ(tracker.observe(5 + 10'001), SequenceVerdict::restart);
  // Far behind: dropped (it would go out of order), unless the next frame follows it (a new
  // producer run starting there).
  EXPECT_EQ(tracker.observe(3), SequenceVerdict::late);
  EXPECT_EQ(tracker.observe(4), SequenceVerdict::restart);
  EXPECT_EQ(tracker.observe(5), SequenceVerdict::in_order);
  EXPECT_EQ(tracker.counters().frames_lost, 3U);
  EXPECT_EQ(tracker.counters().late, 1U);
}

// A frame more than the reorder window late is dropped and counted, not taken for a restart
// that would publish it out of order; the run goes on as if it never came.
TEST(SequenceTracker, AFrameFarLateIsDroppedNotARestart) {
  SequenceTracker tracker;
  for (std::uint64_t s = 0; s < 50; ++s) (void)tracker.observe(s);
  for (std::uint64_t late : {40, 30, 10}) {
    EXPECT_EQ(tracker.observe(late), SequenceVerdict::late) << late;
  }
  for (std::uint64_t s = 50; s < 60; ++s) {
    EXPECT_EQ(tracker.observe(s), SequenceVerdict::in_order) << s;
  }
  EXPECT_EQ(tracker.counters().late, 3U);
  EXPECT_EQ(tracker.counters().restarts, 0U);
  EXPECT_EQ(tracker.counters().frames_lost, 0U);
  EXPECT_FALSE(accepted(SequenceVerdict::late));
}

// ---- InputPlausibility -----------------------------------------------------------------

engine::Vector frame_of(const std::vector<double>& xyz) {
  engine::Vector v(static_cast<Eigen::Index>(xyz.size()));
  for (std::size_t i = 0; i < xyz.size(); ++i) v(static_cast<Eigen::Index>(i)) = xyz[i];
  return v;
}

TEST(InputPlausibility, ZeroPositionIsRejectedAsMissing) {
  InputPlausibility policy(50.0, 100.0, 2);
  engine::Vector v = frame_of({0, 0, 0, 10, 20, 30});
  std::vector<std::uint32_t> rejected;
  CounterMap counts;
  policy.judge(v, false, rejected, counts);
  EXPECT_EQ(rejected, std::vector<std::uint32_t>{0});
  EXPECT_EQ(counts.get("zero_position"), 1U);
  EXPECT_TRUE(std::isnan(v(0)));
  EXPECT_EQ(v(3), 10.0);
}

TEST(InputPlausibility, OneFrameSpikeIsRejectedAndARealRelocationCostsOneFrame) {
  InputPlausibility policy(10.0, 100.0, 1);  // 100 mm/frame + slack
  std::vector<std::uint32_t> rejected;
  CounterMap counts;
  auto judge = [&](double x) {
    engine::Vector v = frame_of({x, 0.5, 0.5});
    rejected.clear();
    policy.judge(v, false, rejected, counts);
    return rejected.empty();
  };
  EXPECT_TRUE(judge(100.0));
  EXPECT_TRUE(judge(150.0));
  EXPECT_FALSE(judge(1150.0));  // 1 m in one frame
  EXPECT_TRUE(judge(160.0));    // back: the reference did not move
  EXPECT_FALSE(judge(2000.0));  // relocation: first frame rejected
  EXPECT_TRUE(judge(2001.0));   // confirmed by the next frame
  EXPECT_TRUE(judge(2002.0));
  EXPECT_EQ(counts.get("implausible_jump"), 2U);
}

TEST(InputPlausibility, AllowanceGrowsWithTheFramesSinceTheLastAcceptedSample) {
  InputPlausibility policy(10.0, 100.0, 1);
  // From rest, the acceleration bound: a t² / 2 (2 000 m/s², 10 ms: 100 mm) ...
  EXPECT_NEAR(policy.max_step_mm(1, 0.0), 100.0 + InputPlausibility::slack_mm, 1e-9);
  // ... and never beyond the speed bound (10 m/s × 0.1 s), however fast the marker was.
  EXPECT_NEAR(policy.max_step_mm(10, 0.0), 1000.0 + InputPlausibility::slack_mm, 1e-9);
  EXPECT_NEAR(policy.max_step_mm(1, 5000.0), 100.0 + InputPlausibility::slack_mm, 1e-9);
  // At 2 m/s: v t + a t² / 2 = 20 mm + 100 mm.
  InputPlausibility fast(50.0, 100.0, 1);
  EXPECT_NEAR(fast.max_step_mm(1, 2000.0), 120.0 + InputPlausibility::slack_mm, 1e-9);
  std::vector<std::uint32_t> rejected;
  CounterMap counts;
  engine::Vector v = frame_of({0.5, 0.5, 0.5});
  policy.judge(v, false, rejected, counts);
  for (int i = 0; i < 9; ++i) {
    engine::Vector gap = frame_of({std::nan(""), std::nan(""), std::nan("")});
    policy.judge(gap, false, rejected, counts);
  }
  engine::Vector later = frame_of({900.0, 0.5, 0.5});  // 900 mm after 10 frames: plausible
  policy.judge(later, false, rejected, counts);
  EXPECT_TRUE(rejected.empty());
}

// One frame with the marker at x (y, z fixed) judged by policy: true when accepted.
bool accepted_at(InputPlausibility& policy, double x, CounterMap& counts) {
  engine::Vector v = frame_of({x, 200.0, 900.0});
  std::vector<std::uint32_t> rejected;
  policy.judge(v, false, rejected, counts);
  return rejected.empty();
}

// Issue 19 §7: at 50 Hz the per-frame speed bound alone (50 m/s × 20 ms + 20 mm) let a 1 m
// one-frame jump through as observed.
TEST(InputPlausibility, OneMetreOneFrameJumpAt50HzIsRejected) {
  InputPlausibility policy(InputPlausibility::default_max_speed_m_s, 50.0, 1);
  CounterMap counts;
  auto judge = [&](double x) { return accepted_at(policy, x, counts); };
  for (int t = 0; t < 10; ++t) EXPECT_TRUE(judge(100.0 + 10.0 * t));  // 0.5 m/s
  EXPECT_FALSE(judge(1190.0));  // 1 m beyond where it was headed, in one frame
  EXPECT_TRUE(judge(200.0));    // back where it should be: the reference did not move
  EXPECT_EQ(counts.get("implausible_jump"), 1U);
}

// Issue 19 §7: at 100 Hz 0.5 m steps (each within 50 m/s × 10 ms + 20 mm of the last accepted
// position) carried a marker 2 m in 4 frames.
TEST(InputPlausibility, HalfMetreStepsAt100HzDoNotCarryAMarkerAway) {
  InputPlausibility policy(InputPlausibility::default_max_speed_m_s, 100.0, 1);
  CounterMap counts;
  auto judge = [&](double x) { return accepted_at(policy, x, counts); };
  for (int t = 0; t < 10; ++t) EXPECT_TRUE(judge(100.0 + 5.0 * t));  // 0.5 m/s
  for (int step = 1; step <= 4; ++step) {
    EXPECT_FALSE(judge(145.0 + 500.0 * step)) << "step " << step;
  }
  EXPECT_EQ(counts.get("implausible_jump"), 4U);
  EXPECT_TRUE(judge(195.0));  // the marker where it really is: accepted
  // A marker that really moves at 20 m/s (0.2 m per frame) passes, also after a short gap.
  InputPlausibility fast(InputPlausibility::default_max_speed_m_s, 100.0, 1);
  CounterMap fast_counts;
  std::vector<std::uint32_t> rejected;
  double x = 0.0;
  double speed_mm_frame = 0.0;
  for (int t = 0; t < 40; ++t) {
    speed_mm_frame = std::min(200.0, speed_mm_frame + 100.0);  // 1 000 m/s² up to 20 m/s
    x += speed_mm_frame;
    engine::Vector v = frame_of({x, 200.0, 900.0});
    if (t == 20 || t == 21) v.setConstant(std::nan(""));  // two frames missing
    fast.judge(v, false, rejected, fast_counts);
  }
  EXPECT_EQ(fast_counts.get("implausible_jump"), 0U);
}

TEST(InputPlausibility, RejectsNothingOnTheBundledRecordingsAtTheDefaultSpeed) {
  // Golden: real motion at the default limit passes (this fails if the default is too tight).
  int files = 0;
  std::vector<std::filesystem::directory_entry> entries;
  for (const std::filesystem::path& dir : {std::filesystem::path(MARKERFILL_TEST_DATA_DIR),
                                           std::filesystem::path(MARKERFILL_SHARED_DATA_DIR)}) {
    if (!std::filesystem::is_directory(dir)) continue;  // shared data is optional
    for (const auto& entry : std::filesystem::directory_iterator(dir)) entries.push_back(entry);
  }
  for (const auto& entry : entries) {
    const std::string ext = entry.path().extension().string();
    if (ext != ".c3d" && ext != ".trc" && ext != ".csv") continue;
    formats::Result<formats::Trial> read = formats::read_trial(entry.path().string());
    if (!read) continue;
    const formats::Trial& trial = *read;
    if (!(trial.rate_hz > 0.0)) continue;
    double mm_per_unit = 1.0;
    if (trial.units == "m") mm_per_unit = 1000.0;
    if (trial.units == "cm") mm_per_unit = 10.0;
    ++files;
    InputPlausibility policy(InputPlausibility::default_max_speed_m_s, trial.rate_hz,
                             static_cast<std::size_t>(trial.marker_count()));
    CounterMap counts;
    std::vector<std::uint32_t> rejected;
    for (Eigen::Index t = 0; t < trial.positions.rows(); ++t) {
      engine::Vector v = trial.positions.row(t).transpose() * mm_per_unit;
      policy.judge(v, false, rejected, counts);
    }
    EXPECT_EQ(counts.get("implausible_jump"), 0U) << entry.path();
  }
  EXPECT_GT(files, 5);
}

// ---- AdmissionControl ------------------------------------------------------------------

// The rejection reason, or "" when admitted.
std::string rejection(const Expected<void, Error>& admitted) {
  return admitted ? std::string() : admitted.error().message;
}

TEST(AdmissionControl, OwnersPeersBudgetAndRelease) {
  Config config;
  config.max_streams_per_peer = 2;
  config.memory_budget_bytes = AdmissionControl::estimate_stream_bytes(config, 100, 100.0) * 3;
  AdmissionControl admission(config);
  EXPECT_TRUE(admission.admit_metadata("a", "alice", 100, 100.0, 500, 0));
  EXPECT_EQ(rejection(admission.admit_metadata("a", "mallory", 100, 100.0, 500, 0)),
            "not_stream_owner");
  EXPECT_FALSE(admission.may_feed("a", "mallory"));
  EXPECT_TRUE(admission.may_feed("a", "alice"));
  EXPECT_TRUE(admission.admit_metadata("b", "alice", 100, 100.0, 500, 0));
  EXPECT_EQ(rejection(admission.admit_metadata("c", "alice", 100, 100.0, 500, 0)),
            "too_many_streams_per_peer");
  EXPECT_TRUE(admission.admit_metadata("c", "bob", 100, 100.0, 500, 0));
  EXPECT_EQ(rejection(admission.admit_metadata("d", "bob", 100, 100.0, 500, 0)), "memory_budget");
  EXPECT_EQ(rejection(admission.admit_metadata("d", "bob", 10, 100.0, 1'000'000, 0)),
            "metadata_too_large");
  admission.release("a");
  EXPECT_TRUE(admission.admit_metadata("d", "bob", 100, 100.0, 500, 0));
  EXPECT_EQ(admission.reserved_bytes(),
            3 * AdmissionControl::estimate_stream_bytes(config, 100, 100.0));
  // Idle release.
  admission.touch("b", 5'000'000'000);
  const std::vector<std::string> idle =
      admission.idle_streams(config.stream_release_ms * 1'000'000 + 1);
  EXPECT_EQ(idle, (std::vector<std::string>{"c", "d"}));
}

TEST(AdmissionControl, EstimateGrowsWithMarkers) {
  Config config;
  const double small =
      static_cast<double>(AdmissionControl::estimate_stream_bytes(config, 256, 100.0));
  const double large =
      static_cast<double>(AdmissionControl::estimate_stream_bytes(config, 512, 100.0));
  // Quadratic model memory plus the exemplar's bounded part (linear, then constant).
  EXPECT_GT(large / small, 2.0);
  // 512 markers: at least the 58 MiB measured in issue 9.
  EXPECT_GT(large, 58.0 * 1024 * 1024);
  EXPECT_GT(AdmissionControl::default_budget_bytes(), 0);
}

// ---- Endpoints and config --------------------------------------------------------------

TEST(Endpoint, ParsesAndRejects) {
  for (const char* good : {"tcp://127.0.0.1:5555", "tcp://127.0.0.1:*", "tcp://localhost:1",
                           "tcp://[::1]:65535", "ipc:///tmp/x", "inproc://a"}) {
    EXPECT_TRUE(parse_endpoint(good).ok()) << good;
  }
  for (const char* bad :
       {"foo://bar", "tcp://127.0.0.1:99999", "tcp://127.0.0.1:0", "tcp://127.0.0.1", "tcp://:5555",
        "tcp://127.0.0.1:55x", "ipc://", "127.0.0.1:5555", "tcp://a b:1"}) {
    EXPECT_TRUE(!parse_endpoint(bad).ok()) << bad;
  }
  EXPECT_TRUE(is_local_only(parse_endpoint("tcp://127.0.0.1:1").value()));
  EXPECT_FALSE(is_local_only(parse_endpoint("tcp://0.0.0.0:1").value()));
  EXPECT_FALSE(is_local_only(parse_endpoint("tcp://*:1").value()));
  EXPECT_FALSE(is_local_only(parse_endpoint("tcp://127.0.0.1.evil.com:1").value()));
}

TEST(ConfigChecks, NonLoopbackNeedsCurveOrInsecure) {
  Config config;
  config.input_endpoint = "tcp://0.0.0.0:5555";
  ASSERT_FALSE(validate(config));
  EXPECT_NE(validate(config).error().message.find("--insecure"), std::string::npos);
  config.insecure = true;
  EXPECT_TRUE(validate(config));
  config.insecure = false;
  config.curve_key_file = "server.key";
  EXPECT_FALSE(validate(config));  // the allow list is missing
  config.curve_allow_file = "clients.pub";
  EXPECT_TRUE(validate(config));
  config.output_endpoint = "tcp://127.0.0.1:99999";
  EXPECT_FALSE(validate(config));
}

TEST(ConfigChecks, DuplicateJsonKeysAreRejected) {
  const std::filesystem::path path = std::filesystem::temp_directory_path() /
                                     ("markerfill_dup_" + std::to_string(::getpid()) + ".json");
  {
    std::ofstream out(path);
    out << R"({"lag_s": 0.1, "model": {"tol": 0.01, "tol": 0.02}})";
  }
  Config config;
  const Expected<void, Error> loaded = load_config_file(path.string(), config);
  ASSERT_FALSE(loaded);
  EXPECT_NE(loaded.error().message.find("duplicate key tol"), std::string::npos)
      << loaded.error().message;
  {
    std::ofstream out(path);
    out << R"({"lag_s": 0.1, "model": {"tol": 0.01}, "x": {"tol": 1}})";
  }
  const Expected<void, Error> other = load_config_file(path.string(), config);
  ASSERT_FALSE(other);  // unknown key x, not a duplicate: the same key in two objects is fine
  EXPECT_EQ(other.error().message.find("duplicate"), std::string::npos);
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace markerfill::server
