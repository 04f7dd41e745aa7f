#include "markerfill/engine/training_stats.hpp"

#include <gtest/gtest.h>

#include <random>

#include "synthetic.hpp"

namespace markerfill::engine {
namespace {

// Law: the blocked pairwise moments equal the direct sums over frames, for any block size.
TEST(TrainingStats, PairwiseMomentsEqualDirectSums) {
  for (unsigned seed = 1; seed <= 6; ++seed) {
    const Eigen::Index markers = 2 + seed % 4;
    const Eigen::Index T = 37 + 11 * seed;
    FrameMatrix y = testing::low_rank_motion(T, markers, 2, 1.0, seed);
    std::mt19937 rng(seed);
    std::bernoulli_distribution hide(0.2);
    for (Eigen::Index t = 0; t < T; ++t) {
      for (Eigen::Index k = 0; k < markers; ++k) {
        if (hide(rng)) y.row(t).segment(3 * k, 3).setConstant(std::nan(""));
      }
    }
    TrainingStats stats(3 * markers, 1 + static_cast<Eigen::Index>(seed * 5));
    for (Eigen::Index t = 0; t < T; ++t) stats.add(y.row(t).transpose());
    EXPECT_EQ(stats.frame_count(), T);

    const Vector& shift = stats.shift();
    const Eigen::Index D = 3 * markers;
    std::int64_t complete = 0;
    for (Eigen::Index t = 0; t < T; ++t) complete += y.row(t).array().isFinite().all();
    EXPECT_EQ(stats.complete_frame_count(), complete);
    for (Eigen::Index i = 0; i < D; ++i) {
      for (Eigen::Index j = 0; j < D; ++j) {
        double n = 0, s1 = 0, s2 = 0;
        for (Eigen::Index t = 0; t < T; ++t) {
          if (std::isfinite(y(t, i)) && std::isfinite(y(t, j))) {
            n += 1;
            s1 += y(t, i) - shift(i);
            s2 += (y(t, i) - shift(i)) * (y(t, j) - shift(j));
          }
        }
        EXPECT_EQ(stats.pair_counts()(i, j), n);
        EXPECT_NEAR(stats.pair_sums()(i, j), s1, 1e-9 * (1 + std::abs(s1)));
        EXPECT_NEAR(stats.pair_products()(i, j), s2, 1e-9 * (1 + std::abs(s2)));
      }
    }
  }
}

TEST(TrainingStats, FrameDifferencesHandChecked) {
  TrainingStats stats(3);
  Vector a(3), b(3), c(3);
  a << 0, 0, 0;
  b << 1, 2, 3;
  c << 4, 2, 1;
  stats.add(a);
  stats.add(b);
  stats.add(c);
  // x diffs 1, 3; y diffs 2, 0; z diffs 3, -2.
  EXPECT_DOUBLE_EQ(stats.diff_count()(0), 2);
  EXPECT_DOUBLE_EQ(stats.diff_sum()(0), 4);
  EXPECT_DOUBLE_EQ(stats.diff_square_sum()(0), 10);
  EXPECT_DOUBLE_EQ(stats.diff_sum()(2), 1);
  EXPECT_DOUBLE_EQ(stats.diff_square_sum()(2), 13);
}

}  // namespace
}  // namespace markerfill::engine
