#include "markerfill/engine/streaming_filler.hpp"

#include <gtest/gtest.h>

#include "markerfill/engine/offline_filler.hpp"
#include "synthetic.hpp"

namespace markerfill::engine {
namespace {

FrameMatrix gappy(unsigned seed) {
  FrameMatrix y = testing::low_rank_motion(150, 6, 3, 1.0, seed);
  testing::punch_gap(y, 1, 20, 30);
  testing::punch_gap(y, 4, 70, 50);
  for (Eigen::Index t = 100; t < 104; ++t) y.row(t).setConstant(std::nan(""));
  return y;
}

std::vector<StreamFrame> run(const FrameMatrix& y, StreamingOptions options,
                             std::vector<StreamFrame>* live = nullptr) {
  StreamingFiller filler(y.cols(), std::move(options));
  std::vector<StreamFrame> smoothed;
  for (Eigen::Index t = 0; t < y.rows(); ++t) {
    StreamFrame l = filler.push(y.row(t).transpose(), smoothed);
    if (live != nullptr) live->push_back(std::move(l));
  }
  filler.flush(smoothed);
  return smoothed;
}

// Warm-up over the whole trial and a lag covering it: the stream equals the offline smoother.
TEST(StreamingFiller, WholeTrialWarmupAndLongLagEqualsOffline) {
  for (unsigned seed = 1; seed <= 3; ++seed) {
    const FrameMatrix y = gappy(seed);
    StreamingOptions options;
    options.warmup_frames = y.rows();
    options.lag_frames = y.rows();
    options.tolerance_candidates.clear();
    options.fuse_relational = false;  // the published smoother alone
    const std::vector<StreamFrame> smoothed = run(y, options);
    FillOptions fill_options;
    fill_options.model = options.model;
    fill_options.output = options.output;
    fill_options.refine = false;
    fill_options.tolerance_candidates.clear();
    const FillResult offline = fill_offline(y, fill_options);
    ASSERT_EQ(static_cast<Eigen::Index>(smoothed.size()), y.rows());
    for (Eigen::Index t = 0; t < y.rows(); ++t) {
      const StreamFrame& f = smoothed[static_cast<std::size_t>(t)];
      ASSERT_EQ(f.index, t);
      for (Eigen::Index i = 0; i < y.cols(); ++i) {
        EXPECT_NEAR(f.positions(i), offline.positions(t, i),
                    1e-9 * (1 + std::abs(offline.positions(t, i))));
      }
      for (Eigen::Index k = 0; k < 6; ++k) {
        EXPECT_EQ(f.states[static_cast<std::size_t>(k)], offline.state(t, k));
        if (std::isfinite(offline.sd(t, k))) {
          EXPECT_NEAR(f.sd(k), offline.sd(t, k), 1e-9 * offline.sd(t, k));
        }
      }
    }
  }
}

// Every input frame gives one live and one smoothed frame, in order; lag 0 smoothed == live.
TEST(StreamingFiller, EveryFrameOnceInOrderAndLagZeroEqualsLive) {
  const FrameMatrix y = gappy(7);
  StreamingOptions options;
  options.warmup_frames = 40;
  options.lag_frames = 0;
  std::vector<StreamFrame> live;
  const std::vector<StreamFrame> smoothed = run(y, options, &live);
  ASSERT_EQ(static_cast<Eigen::Index>(smoothed.size()), y.rows());
  ASSERT_EQ(static_cast<Eigen::Index>(live.size()), y.rows());
  for (Eigen::Index t = 0; t < y.rows(); ++t) {
    const std::size_t ts = static_cast<std::size_t>(t);
    EXPECT_EQ(smoothed[ts].index, t);
    EXPECT_EQ(live[ts].index, t);
    EXPECT_EQ(live[ts].warming_up, live[ts].model_version == 0);
    for (Eigen::Index i = 0; i < y.cols(); ++i) {
      const double a = smoothed[ts].positions(i);
      const double b = live[ts].positions(i);
      EXPECT_TRUE((std::isnan(a) && std::isnan(b)) || a == b) << t;
    }
  }
  EXPECT_TRUE(live[39].warming_up);
  EXPECT_FALSE(live.back().warming_up);
  // Warm-up frames are filled (relational fill, no model yet) on both topics.
  EXPECT_EQ(smoothed[25].states[1], SampleState::filled);
  EXPECT_EQ(live[25].states[1], SampleState::filled);
  EXPECT_NE(live[25].predictors[1] & predictor_relational, 0);
}

TEST(StreamingFiller, LagDelaysSmoothedOutput) {
  const FrameMatrix y = gappy(9);
  StreamingOptions options;
  options.warmup_frames = 30;
  options.lag_frames = 12;
  StreamingFiller filler(y.cols(), options);
  std::vector<StreamFrame> smoothed;
  for (Eigen::Index t = 0; t < y.rows(); ++t) {
    const std::size_t before = smoothed.size();
    filler.push(y.row(t).transpose(), smoothed);
    // No burst at the end of the warm-up: one smoothed frame per push after the first lag.
    EXPECT_EQ(smoothed.size(), t < 12 ? 0U : before + 1) << t;
    if (t >= 12) {
      EXPECT_EQ(smoothed.back().index, t - 12);
    }
  }
  filler.flush(smoothed);
  EXPECT_EQ(static_cast<Eigen::Index>(smoothed.size()), y.rows());
}

}  // namespace
}  // namespace markerfill::engine
