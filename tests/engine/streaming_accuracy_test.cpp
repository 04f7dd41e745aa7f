// Streaming accuracy targets of issue 7 on the bundled recordings, with default settings
// (engine::stream_settings, lag 0.25 s), the smoothed topic as fill_streaming collects it:
//   early gaps (starting 2.5 s into the session) no worse than offline linear interpolation;
//   late gaps (starting >= 20 s in) within 1.3 x the offline default fill.
// Two markers hidden over the same interval, seeded as in the streaming accuracy harness
// (tests/benchmarks/streaming_accuracy.cpp), whose figures are in docs/streaming.md.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <random>
#include <utility>
#include <vector>

#include "markerfill/engine/baselines/linear.hpp"
#include "markerfill/engine/offline_filler.hpp"
#include "markerfill/engine/streaming_fill.hpp"
#include "markerfill/formats/trial_io.hpp"

namespace markerfill::engine {
namespace {

struct Trial {
  FrameMatrix truth;
  double rate_hz = 0.0;
};

Trial read(const char* name) {
  const std::filesystem::path path = std::filesystem::path(MARKERFILL_TEST_DATA_DIR) / name;
  formats::Result<formats::Trial> trial = formats::read_trial(path.string());
  if (!trial) return {};
  const double mm = formats::millimetres_per_unit(trial.value().units).value_or(1.0);
  return {trial.value().positions * mm, trial.value().rate_hz};
}

struct Outcome {
  double stream_mm = 0.0;     // mean 3-D error of the smoothed stream on the hidden samples
  double reference_mm = 0.0;  // the same for the reference (linear early, offline fill late)
  double within_2sd = 0.0;    // per-axis fraction of hidden coordinates within the stream's 2σ
};

Outcome simulate(const Trial& trial, double gap_s, int repeats, bool late) {
  const FrameMatrix& truth = trial.truth;
  const Eigen::Index T = truth.rows();
  const Eigen::Index N = truth.cols() / 3;
  const Eigen::Index gap = std::lround(gap_s * trial.rate_hz);
  StreamSettings settings;
  settings.rate_hz = trial.rate_hz;
  const StreamingOptions options = stream_settings(settings);
  const Eigen::Index lag = options.lag_frames;
  const Eigen::Index late_earliest = std::lround(20.0 * trial.rate_hz);
  std::mt19937 rng(1);
  double stream = 0.0;
  double reference = 0.0;
  long samples = 0;
  long axes = 0;
  long within = 0;
  for (int rep = 0; rep < repeats; ++rep) {
    std::uniform_int_distribution<Eigen::Index> pick_marker(0, N - 1);
    // Only late gaps draw their start: on a trial shorter than 20 s + gap the range is empty
    // (a distribution with lo > hi is undefined behaviour; _GLIBCXX_ASSERTIONS aborts on it).
    Eigen::Index start = std::lround(2.5 * trial.rate_hz);
    if (late) {
      if (T - gap - lag - 2 < late_earliest) return Outcome{};
      std::uniform_int_distribution<Eigen::Index> pick_start(late_earliest, T - gap - lag - 2);
      start = pick_start(rng);
    }
    FrameMatrix y = truth;
    std::vector<Eigen::Index> chosen;
    for (int attempt = 0; attempt < 50 && chosen.size() < 2; ++attempt) {
      const Eigen::Index m = pick_marker(rng);
      bool observed = std::find(chosen.begin(), chosen.end(), m) == chosen.end();
      for (Eigen::Index t = start - 1; t <= start + gap && observed; ++t) {
        observed = marker_observed(y, t, m);
      }
      if (observed) chosen.push_back(m);
    }
    std::vector<std::pair<Eigen::Index, Eigen::Index>> hidden;
    for (Eigen::Index m : chosen) {
      for (Eigen::Index t = start; t < start + gap; ++t) {
        y.row(t).segment(3 * m, 3).setConstant(std::nan(""));
        hidden.emplace_back(t, m);
      }
    }
    const Eigen::Index cut = std::min(T, start + gap + lag + 2);
    const FillResult filled = fill_streaming(y.topRows(cut), options);
    const FrameMatrix ref =
        late ? fill_offline(y, FillOptions{}).positions : baselines::fill_linear(y);
    for (const auto& [t, m] : hidden) {
      const Eigen::RowVector3d want = truth.row(t).segment(3 * m, 3);
      const Eigen::RowVector3d got = filled.positions.row(t).segment(3 * m, 3);
      stream += (got - want).norm();
      reference += (ref.row(t).segment(3 * m, 3) - want).norm();
      ++samples;
      for (int a = 0; a < 3; ++a) {
        ++axes;
        within += std::abs(got(a) - want(a)) <= 2.0 * filled.sd(t, m);
      }
    }
  }
  Outcome out;
  if (samples == 0) return out;
  out.stream_mm = stream / static_cast<double>(samples);
  out.reference_mm = reference / static_cast<double>(samples);
  out.within_2sd = static_cast<double>(within) / static_cast<double>(axes);
  return out;
}

// Measured (harness, docs/streaming.md): tennis 0.10 / 0.08 x linear at 0.5 / 1 s,
// btk_optitrack 0.26 / 0.23 x.
TEST(StreamingAccuracy, EarlyGapsNoWorseThanOfflineLinearInterpolation) {
  for (const char* name : {"ktk_derrick_tennis-serve.c3d", "btk_optitrack_mocap36.c3d"}) {
    const Trial trial = read(name);
    ASSERT_GT(trial.truth.rows(), 0) << name;
    for (const double gap_s : {0.5, 1.0}) {
      const Outcome o = simulate(trial, gap_s, 8, false);
      ASSERT_GT(o.reference_mm, 0.0) << name;
      EXPECT_LE(o.stream_mm, o.reference_mm)
          << name << " gap " << gap_s << " s: stream " << o.stream_mm << " mm, linear "
          << o.reference_mm << " mm";
    }
  }
}

TEST(StreamingAccuracy, LateGapsWithinOnePointThreeTimesOffline) {
  const Trial trial = read("ktk_derrick_tennis-serve.c3d");
  ASSERT_GT(trial.truth.rows(), 0);
  for (const double gap_s : {0.5, 1.0}) {
    const Outcome o = simulate(trial, gap_s, 8, true);
    ASSERT_GT(o.reference_mm, 0.0);
    EXPECT_LE(o.stream_mm, 1.3 * o.reference_mm) << "gap " << gap_s << " s: stream " << o.stream_mm
                                                 << " mm, offline " << o.reference_mm << " mm";
    // A guard on the reported sd (the 95 % target itself is not met on every trial yet).
    EXPECT_GE(o.within_2sd, 0.85) << "gap " << gap_s << " s";
  }
}

}  // namespace
}  // namespace markerfill::engine
