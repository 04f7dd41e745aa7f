// The gap policy: over random trials and settings, no sample in an untrusted gap stays valid,
// trusted and observed samples are untouched, and the counts add up.
#include "markerfill/engine/gap_policy.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

namespace markerfill::engine {
namespace {

const double nan = std::numeric_limits<double>::quiet_NaN();

struct Trial {
  FrameMatrix input;  // NaN = missing
  FillResult filled;  // every missing sample "filled" (coasted in frames with no marker seen)
};

Trial random_trial(std::mt19937& rng) {
  const Eigen::Index frames = std::uniform_int_distribution<Eigen::Index>(1, 120)(rng);
  const Eigen::Index markers = std::uniform_int_distribution<Eigen::Index>(1, 6)(rng);
  Trial trial;
  trial.input = FrameMatrix::Constant(frames, 3 * markers, 1.0);
  std::uniform_real_distribution<double> value(-500.0, 500.0);
  for (Eigen::Index t = 0; t < frames; ++t) {
    for (Eigen::Index c = 0; c < 3 * markers; ++c) trial.input(t, c) = value(rng);
  }
  // Gaps of random length anywhere (edges included), and a few whole empty frames.
  const int gaps = std::uniform_int_distribution<int>(0, 8)(rng);
  for (int g = 0; g < gaps; ++g) {
    const Eigen::Index k = std::uniform_int_distribution<Eigen::Index>(0, markers - 1)(rng);
    const Eigen::Index start = std::uniform_int_distribution<Eigen::Index>(0, frames - 1)(rng);
    const Eigen::Index length =
        std::uniform_int_distribution<Eigen::Index>(1, std::max<Eigen::Index>(1, frames / 3))(rng);
    for (Eigen::Index t = start; t < std::min(frames, start + length); ++t) {
      trial.input.block<1, 3>(t, 3 * k).setConstant(nan);
    }
  }
  const int empty = std::uniform_int_distribution<int>(0, 3)(rng);
  for (int e = 0; e < empty; ++e) {
    const Eigen::Index t = std::uniform_int_distribution<Eigen::Index>(0, frames - 1)(rng);
    trial.input.row(t).setConstant(nan);
  }
  FillResult& out = trial.filled;
  out.positions = trial.input;
  out.sd = FrameMatrix::Constant(frames, markers, nan);
  out.states.assign(static_cast<std::size_t>(frames * markers), SampleState::observed);
  out.predictors.assign(out.states.size(), predictor_none);
  for (Eigen::Index t = 0; t < frames; ++t) {
    bool seen = false;
    for (Eigen::Index k = 0; k < markers; ++k) seen = seen || marker_observed(trial.input, t, k);
    for (Eigen::Index k = 0; k < markers; ++k) {
      if (marker_observed(trial.input, t, k)) continue;
      const std::size_t i = static_cast<std::size_t>(t * markers + k);
      // A marker is sometimes unfillable instead (as the engine leaves never-seen markers).
      if (std::uniform_int_distribution<int>(0, 9)(rng) == 0) {
        out.states[i] = SampleState::unfillable;
        continue;
      }
      out.positions.block<1, 3>(t, 3 * k).setConstant(7.0);
      out.sd(t, k) = 2.0;
      out.states[i] = seen ? SampleState::filled : SampleState::coasted;
      out.predictors[i] = predictor_subspace;
    }
  }
  return trial;
}

// Per sample: the length of its gap and whether the gap touches the first or last frame.
struct GapInfo {
  Eigen::Index length = 0;
  bool edge = false;
};

std::vector<GapInfo> gap_info(const FrameMatrix& input) {
  const Eigen::Index frames = input.rows();
  const Eigen::Index markers = input.cols() / 3;
  std::vector<GapInfo> info(static_cast<std::size_t>(frames * markers));
  for (Eigen::Index k = 0; k < markers; ++k) {
    for (Eigen::Index t = 0; t < frames;) {
      if (marker_observed(input, t, k)) {
        ++t;
        continue;
      }
      Eigen::Index end = t;
      while (end < frames && !marker_observed(input, end, k)) ++end;
      for (Eigen::Index g = t; g < end; ++g) {
        info[static_cast<std::size_t>(g * markers + k)] = GapInfo{end - t, t == 0 || end == frames};
      }
      t = end;
    }
  }
  return info;
}

TEST(GapPolicy, NoUntrustedSampleStaysValidAndTheCountsAddUp) {
  std::mt19937 rng(18);
  for (int round = 0; round < 400; ++round) {
    const Trial trial = random_trial(rng);
    GapPolicy policy;
    policy.edges = std::uniform_int_distribution<int>(0, 1)(rng) ? EdgeGaps::fill : EdgeGaps::leave;
    if (std::uniform_int_distribution<int>(0, 2)(rng) > 0) {
      policy.max_gap_frames = std::uniform_int_distribution<std::int64_t>(0, 30)(rng);
    }
    FillResult result = trial.filled;
    FillReport report;
    report.filled_samples = -1;  // recounted
    const GapPolicyCounts counts = apply_gap_policy(trial.input, policy, result, &report);

    const Eigen::Index frames = trial.input.rows();
    const Eigen::Index markers = trial.input.cols() / 3;
    const std::vector<GapInfo> info = gap_info(trial.input);
    std::int64_t observed = 0, filled = 0, unfillable = 0, missing = 0, set_missing = 0;
    std::int64_t edge = 0, long_gap = 0, empty = 0;
    for (Eigen::Index t = 0; t < frames; ++t) {
      bool seen = false;
      for (Eigen::Index k = 0; k < markers; ++k) seen = seen || marker_observed(trial.input, t, k);
      for (Eigen::Index k = 0; k < markers; ++k) {
        const std::size_t i = static_cast<std::size_t>(t * markers + k);
        const SampleState state = result.states[i];
        observed += state == SampleState::observed;
        filled += state == SampleState::filled || state == SampleState::coasted;
        unfillable += state == SampleState::unfillable;
        missing += state == SampleState::missing;
        if (marker_observed(trial.input, t, k)) {
          ASSERT_EQ(state, SampleState::observed);
          const bool same = (result.positions.block<1, 3>(t, 3 * k).array() ==
                             trial.input.block<1, 3>(t, 3 * k).array())
                                .all();
          ASSERT_TRUE(same);
          continue;
        }
        const bool untrusted_edge = info[i].edge && policy.edges == EdgeGaps::leave;
        const bool too_long = policy.max_gap_frames && info[i].length > *policy.max_gap_frames;
        const bool untrusted = untrusted_edge || too_long || !seen;
        if (untrusted && trial.filled.states[i] == SampleState::unfillable) {
          ASSERT_EQ(state, SampleState::unfillable);  // had no estimate: not taken back
        } else if (untrusted) {
          // Never valid: missing, no position, no sd, no predictor.
          ASSERT_EQ(state, SampleState::missing) << round << " " << t << "," << k;
          const bool no_position = result.positions.block<1, 3>(t, 3 * k).array().isNaN().all();
          ASSERT_TRUE(no_position);
          ASSERT_TRUE(std::isnan(result.sd(t, k)));
          ASSERT_EQ(result.predictors[i], predictor_none);
          ++set_missing;
          edge += untrusted_edge;
          long_gap += !untrusted_edge && too_long;
          empty += !untrusted_edge && !too_long;
        } else {
          // Trusted: exactly as the filler left it.
          ASSERT_EQ(state, trial.filled.states[i]);
          ASSERT_EQ(result.predictors[i], trial.filled.predictors[i]);
        }
      }
    }
    EXPECT_EQ(observed + filled + unfillable + missing, frames * markers);
    EXPECT_EQ(counts.total(), set_missing);
    EXPECT_EQ(missing, set_missing);  // the filler left none missing here
    EXPECT_EQ(counts.edge_gap_samples, edge);
    EXPECT_EQ(counts.long_gap_samples, long_gap);
    EXPECT_EQ(counts.empty_frame_samples, empty);
    EXPECT_EQ(report.filled_samples, filled);
    EXPECT_EQ(report.unfillable_samples, unfillable);
  }
}

// Edges filled and no cap: only the frames with no marker seen are taken back.
TEST(GapPolicy, PermissivePolicyTakesBackOnlyEmptyFrames) {
  FrameMatrix input = FrameMatrix::Constant(10, 6, 1.0);
  input.block(0, 0, 3, 3).setConstant(nan);  // leading gap of marker 0
  input.row(5).setConstant(nan);             // no marker seen
  FillResult result;
  result.positions = FrameMatrix::Constant(10, 6, 1.0);
  result.sd = FrameMatrix::Constant(10, 2, 0.5);
  result.states.assign(20, SampleState::observed);
  for (int t = 0; t < 3; ++t) result.states[static_cast<std::size_t>(2 * t)] = SampleState::filled;
  result.states[10] = result.states[11] = SampleState::coasted;
  GapPolicy policy;
  policy.edges = EdgeGaps::fill;
  const GapPolicyCounts counts = apply_gap_policy(input, policy, result);
  EXPECT_EQ(counts.edge_gap_samples, 0);
  EXPECT_EQ(counts.long_gap_samples, 0);
  EXPECT_EQ(counts.empty_frame_samples, 2);
  EXPECT_EQ(result.states[0], SampleState::filled);
  EXPECT_EQ(result.states[10], SampleState::missing);
  EXPECT_EQ(result.states[11], SampleState::missing);
  // The default policy leaves the leading gap too; a cap of 2 frames would as well.
  result.states[10] = result.states[11] = SampleState::coasted;
  const GapPolicyCounts strict = apply_gap_policy(input, GapPolicy{}, result);
  EXPECT_EQ(strict.edge_gap_samples, 3);
  EXPECT_EQ(strict.empty_frame_samples, 2);
  EXPECT_EQ(result.states[0], SampleState::missing);
}

}  // namespace
}  // namespace markerfill::engine
