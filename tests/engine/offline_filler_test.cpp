#include "markerfill/engine/offline_filler.hpp"

#include <gtest/gtest.h>

#include <random>

#include "synthetic.hpp"

namespace markerfill::engine {
namespace {

// Low-rank motion observed with noise σ; 1-2 markers hidden over long gaps. The fill of a
// hidden coordinate cannot beat the sample's own noise σ (it is not observed); with the
// subspace estimated from ~D noisy coordinates per frame, the extra error is a fraction of σ.
// So the per-coordinate RMS error against the noisy truth must stay below 1.5σ. (Tested
// without the boundary refinement: it carries the boundary frames' own noise into the gap,
// which pays off on real data — model bias is smooth — but not on this exact-rank model.)
TEST(OfflineFiller, RecoversLowRankMotionWithinNoiseBound) {
  for (unsigned seed = 1; seed <= 6; ++seed) {
    const double sigma = 0.5 * seed;
    const Eigen::Index markers = 8 + seed;
    const FrameMatrix truth = testing::low_rank_motion(500, markers, 3, sigma, seed);
    FrameMatrix y = truth;
    std::mt19937 rng(seed);
    std::uniform_int_distribution<Eigen::Index> marker(0, markers - 1);
    const Eigen::Index m1 = marker(rng);
    const Eigen::Index m2 = (m1 + 1 + marker(rng) % (markers - 1)) % markers;
    testing::punch_gap(y, m1, 100, 120);
    testing::punch_gap(y, m2, 150, 100);
    FillOptions options;
    options.model.rank = 3;
    options.refine = false;
    FillReport report;
    const FillResult r = fill_offline(y, options, &report);
    double sq = 0;
    int n = 0;
    for (Eigen::Index t = 0; t < y.rows(); ++t) {
      for (Eigen::Index k = 0; k < markers; ++k) {
        if (r.state(t, k) != SampleState::filled) continue;
        sq += (r.positions.row(t).segment(3 * k, 3) - truth.row(t).segment(3 * k, 3)).squaredNorm();
        n += 3;
      }
    }
    ASSERT_EQ(n, 3 * (120 + 100));
    EXPECT_EQ(report.filled_samples, 220);
    EXPECT_LT(std::sqrt(sq / n), 1.5 * sigma) << "seed " << seed;
  }
}

TEST(OfflineFiller, ObservedSamplesPassUnchanged) {
  FrameMatrix y = testing::low_rank_motion(300, 7, 3, 1.0, 21);
  testing::punch_gap(y, 2, 40, 60);
  testing::punch_gap(y, 5, 10, 200);
  const FillResult r = fill_offline(y, FillOptions{});
  for (Eigen::Index t = 0; t < y.rows(); ++t) {
    for (Eigen::Index k = 0; k < 7; ++k) {
      if (marker_observed(y, t, k)) {
        EXPECT_EQ(r.state(t, k), SampleState::observed);
        for (int a = 0; a < 3; ++a) EXPECT_EQ(r.positions(t, 3 * k + a), y(t, 3 * k + a));
        EXPECT_TRUE(std::isnan(r.sd(t, k)));
      } else {
        EXPECT_EQ(r.state(t, k), SampleState::filled);
        EXPECT_TRUE(r.positions.row(t).segment(3 * k, 3).allFinite());
        EXPECT_GT(r.sd(t, k), 0.0);
      }
    }
  }
}

TEST(OfflineFiller, BlackoutFramesAreFiniteAndFlagged) {
  FrameMatrix y = testing::low_rank_motion(200, 6, 3, 1.0, 4);
  for (Eigen::Index t = 90; t < 100; ++t) y.row(t).setConstant(std::nan(""));
  FillReport report;
  const FillResult r = fill_offline(y, FillOptions{}, &report);
  EXPECT_EQ(report.coasted_frames, 10);
  for (Eigen::Index t = 90; t < 100; ++t) {
    EXPECT_TRUE(r.positions.row(t).allFinite());
    for (Eigen::Index k = 0; k < 6; ++k) EXPECT_EQ(r.state(t, k), SampleState::coasted);
  }
  // The smoothed coast lies between the frames on either side, so errors stay bounded.
  EXPECT_TRUE(r.sd.row(95).allFinite());
}

TEST(OfflineFiller, TrialWithoutCompleteFrameStillFills) {
  const FrameMatrix truth = testing::low_rank_motion(400, 9, 3, 0.5, 5);
  FrameMatrix y = truth;
  for (Eigen::Index t = 0; t < y.rows(); ++t)
    y.row(t).segment(3 * ((t / 20) % 9), 3).setConstant(std::nan(""));
  FillOptions options;
  options.model.rank = 3;
  options.refine = false;
  FillReport report;
  const FillResult r = fill_offline(y, options, &report);
  ASSERT_TRUE(report.model);
  EXPECT_EQ(report.model->training_source, "EM");
  EXPECT_EQ(report.filled_samples, 400);
  double sq = 0;
  for (Eigen::Index t = 0; t < y.rows(); ++t) {
    const Eigen::Index k = (t / 20) % 9;
    sq += (r.positions.row(t).segment(3 * k, 3) - truth.row(t).segment(3 * k, 3)).squaredNorm();
  }
  EXPECT_LT(std::sqrt(sq / (3.0 * 400)), 1.5 * 0.5);
}

TEST(OfflineFiller, NeverObservedMarkerIsUnfillable) {
  const FrameMatrix base = testing::low_rank_motion(200, 5, 3, 1.0, 6);
  FrameMatrix y(base.rows(), base.cols() + 3);
  y << base, FrameMatrix::Constant(base.rows(), 3, std::nan(""));
  FillReport report;
  const FillResult r = fill_offline(y, FillOptions{}, &report);
  EXPECT_EQ(report.unfillable_samples, 200);
  for (Eigen::Index t = 0; t < y.rows(); ++t) {
    EXPECT_EQ(r.state(t, 5), SampleState::unfillable);
    EXPECT_TRUE(r.positions.row(t).segment(15, 3).array().isNaN().all());
    EXPECT_TRUE(r.positions.row(t).head(15).isApprox(base.row(t)));
  }
}

}  // namespace
}  // namespace markerfill::engine
