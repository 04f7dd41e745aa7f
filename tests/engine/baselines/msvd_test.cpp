#include "markerfill/engine/baselines/msvd.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <tuple>
#include <vector>

#include "baseline_test_support.hpp"
#include "markerfill/engine/baselines/linear.hpp"

namespace markerfill::engine::baselines {
namespace {

using testing::kNaN;

// Column offsets plus a random rank-r matrix: rank r after column centring.
FrameMatrix random_low_rank(std::mt19937_64& rng, std::ptrdiff_t frame_count,
                            std::ptrdiff_t col_count, std::ptrdiff_t rank) {
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> offset(-1000.0, 1000.0);
  Matrix scores(frame_count, rank);
  Matrix loadings(rank, col_count);
  for (std::ptrdiff_t i = 0; i < scores.size(); ++i) scores.data()[i] = normal(rng);
  for (std::ptrdiff_t i = 0; i < loadings.size(); ++i) loadings.data()[i] = 100.0 * normal(rng);
  FrameMatrix truth = scores * loadings;
  for (std::ptrdiff_t col = 0; col < col_count; ++col) truth.col(col).array() += offset(rng);
  return truth;
}

// Scattered missing marker samples with probability p; row 0 and at least one sample per marker
// stay observed so every marker is active.
testing::ObservationMask scattered(std::mt19937_64& rng, std::ptrdiff_t frame_count,
                                   std::ptrdiff_t marker_count, double p) {
  testing::ObservationMask mask(frame_count, marker_count);
  std::bernoulli_distribution drop(p);
  for (std::ptrdiff_t frame = 1; frame < frame_count; ++frame) {
    for (std::ptrdiff_t marker = 0; marker < marker_count; ++marker) {
      if (drop(rng)) mask.set(frame, marker, false);
    }
  }
  return mask;
}

double max_abs_error(const FrameMatrix& a, const FrameMatrix& b) {
  return (a - b).cwiseAbs().maxCoeff();
}

double max_abs_centred(const FrameMatrix& truth) {
  const Eigen::RowVectorXd mean = truth.colwise().mean();
  const FrameMatrix centred = truth.rowwise() - mean;
  return centred.cwiseAbs().maxCoeff();
}

// Smooth rank-r data: column offsets plus r sinusoids (a few periods over the recording) mixed
// by random loadings, the kind of data where the linear initial guess is close.
FrameMatrix smooth_low_rank(std::mt19937_64& rng, std::ptrdiff_t frame_count,
                            std::ptrdiff_t col_count, std::ptrdiff_t rank) {
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> frequency(0.02, 0.1);  // rad / frame
  std::uniform_real_distribution<double> offset(-1000.0, 1000.0);
  Matrix scores(frame_count, rank);
  for (std::ptrdiff_t j = 0; j < rank; ++j) {
    const double w = frequency(rng);
    const double phase = 6.0 * normal(rng);
    for (std::ptrdiff_t t = 0; t < frame_count; ++t) {
      scores(t, j) = std::sin(w * static_cast<double>(t) + phase);
    }
  }
  Matrix loadings(rank, col_count);
  for (std::ptrdiff_t i = 0; i < loadings.size(); ++i) loadings.data()[i] = 100.0 * normal(rng);
  FrameMatrix truth = scores * loadings;
  for (std::ptrdiff_t col = 0; col < col_count; ++col) truth.col(col).array() += offset(rng);
  return truth;
}

using RecoveryCase = std::tuple<std::ptrdiff_t, std::ptrdiff_t, std::ptrdiff_t, double>;

// (frames, markers, rank, missing probability) with i.i.d. Gaussian scores, so the linear
// initial guess is poor; covers T >= 2D (Gram path) and T < 2D (SVD path). With the rank fixed at
// the true r, hard-impute converges to the exact completion.
class MsvdFixedRankRecovery : public ::testing::TestWithParam<RecoveryCase> {};

TEST_P(MsvdFixedRankRecovery, RecoversLowRankMatrixFromScatteredMissingSamples) {
  const auto [frame_count, marker_count, rank, p] = GetParam();
  for (std::uint64_t seed = 0; seed < 5; ++seed) {
    std::mt19937_64 rng(seed * 31337 +
                        static_cast<std::uint64_t>(frame_count * 100 + marker_count));
    const FrameMatrix truth = random_low_rank(rng, frame_count, 3 * marker_count, rank);
    const FrameMatrix input =
        testing::apply_mask(truth, scattered(rng, frame_count, marker_count, p));
    MsvdOptions options;
    options.fixed_rank = rank;
    options.convergence_tolerance = 1e-10;
    options.max_iterations = 1000;
    const MsvdResult result = fill_msvd_detailed(input, options);
    testing::expect_observed_passthrough(input, result.positions);
    EXPECT_TRUE(result.converged) << "seed=" << seed;
    EXPECT_EQ(result.rank, rank);
    EXPECT_LT(max_abs_error(result.positions, truth) / max_abs_centred(truth), 1e-6)
        << "seed=" << seed << " iterations=" << result.iterations;
  }
}

INSTANTIATE_TEST_SUITE_P(
    SizesAndRanks, MsvdFixedRankRecovery,
    ::testing::Values(RecoveryCase{60, 5, 2, 0.05}, RecoveryCase{200, 10, 3, 0.1},
                      RecoveryCase{1000, 20, 5, 0.1}, RecoveryCase{500, 8, 1, 0.2},
                      RecoveryCase{400, 30, 8, 0.05}, RecoveryCase{25, 12, 3, 0.05}));

// Default options (energy rule, tolerance 1e-6, 100 iterations) on long smooth recordings: the
// rule settles on the true rank and the fill is exact up to the stopping tolerance. (On short or
// wide recordings the rule can keep d > r components, which then lock in part of the initial
// guess's error: hard-impute with too many components has many fixed points.)
class MsvdEnergyRuleRecovery : public ::testing::TestWithParam<RecoveryCase> {};

TEST_P(MsvdEnergyRuleRecovery, FindsTrueRankAndRecoversSmoothLowRankData) {
  const auto [frame_count, marker_count, rank, p] = GetParam();
  for (std::uint64_t seed = 0; seed < 8; ++seed) {
    std::mt19937_64 rng(seed * 7 + static_cast<std::uint64_t>(frame_count + marker_count));
    const FrameMatrix truth = smooth_low_rank(rng, frame_count, 3 * marker_count, rank);
    const FrameMatrix input =
        testing::apply_mask(truth, scattered(rng, frame_count, marker_count, p));
    const MsvdResult result = fill_msvd_detailed(input);
    testing::expect_observed_passthrough(input, result.positions);
    EXPECT_TRUE(result.converged) << "seed=" << seed;
    EXPECT_EQ(result.rank, rank) << "seed=" << seed;
    EXPECT_LT(max_abs_error(result.positions, truth) / max_abs_centred(truth), 1e-4)
        << "seed=" << seed << " iterations=" << result.iterations;
  }
}

INSTANTIATE_TEST_SUITE_P(SizesAndRanks, MsvdEnergyRuleRecovery,
                         ::testing::Values(RecoveryCase{1000, 20, 5, 0.1},
                                           RecoveryCase{500, 8, 1, 0.2},
                                           RecoveryCase{2000, 10, 3, 0.05}));

// Keeping every component makes the reconstruction the identity: the result is the initial
// guess (linear interpolation, edges held) after one iteration.
TEST(FillMsvd, KeepingAllComponentsReturnsTheInitialGuess) {
  std::mt19937_64 rng(5);
  const FrameMatrix truth = random_low_rank(rng, 80, 3 * 4, 2);
  const FrameMatrix input = testing::apply_mask(truth, scattered(rng, 80, 4, 0.2));
  MsvdOptions options;
  options.fixed_rank = 1000;
  const MsvdResult result = fill_msvd_detailed(input, options);
  EXPECT_EQ(result.rank, 12);
  EXPECT_EQ(result.iterations, 1);
  EXPECT_TRUE(result.converged);
  EXPECT_LT(max_abs_error(result.positions, fill_linear(input)), 1e-9);
}

TEST(FillMsvd, NeverObservedMarkerStaysNaNAndDoesNotEnterTheSvd) {
  std::mt19937_64 rng(7);
  const FrameMatrix truth = random_low_rank(rng, 120, 3 * 6, 3);
  const FrameMatrix base = testing::apply_mask(truth, scattered(rng, 120, 6, 0.1));

  // The same data with a never-observed marker (one stray finite coordinate) inserted at index 2.
  FrameMatrix with_dead(base.rows(), base.cols() + 3);
  with_dead << base.leftCols(6), FrameMatrix::Constant(base.rows(), 3, kNaN), base.rightCols(12);
  with_dead(5, 7) = 1e6;

  const FrameMatrix reference = fill_msvd(base);
  const FrameMatrix filled = fill_msvd(with_dead);
  testing::expect_observed_passthrough(with_dead, filled);
  EXPECT_TRUE(testing::marker_all_nan(filled, 2));
  FrameMatrix without_dead(base.rows(), base.cols());
  without_dead << filled.leftCols(6), filled.rightCols(12);
  EXPECT_LT(max_abs_error(without_dead, reference), 1e-8);
}

TEST(FillMsvd, TranslationEquivariant) {
  for (std::uint64_t seed = 0; seed < 5; ++seed) {
    std::mt19937_64 rng(seed + 50);
    const FrameMatrix truth = random_low_rank(rng, 150, 3 * 5, 2);
    FrameMatrix input = testing::apply_mask(truth, scattered(rng, 150, 5, 0.15));
    const FrameMatrix filled = fill_msvd(input);
    std::uniform_real_distribution<double> shift(-5000.0, 5000.0);
    Eigen::RowVectorXd offset(input.cols());
    for (std::ptrdiff_t col = 0; col < offset.size(); ++col) offset(col) = shift(rng);
    input.rowwise() += offset;
    const FrameMatrix shifted = fill_msvd(input);
    const FrameMatrix unshifted = shifted.rowwise() - offset;
    EXPECT_LT(max_abs_error(unshifted, filled), 1e-6) << "seed=" << seed;
  }
}

TEST(FillMsvd, FullyObservedInputIsReturnedWithoutIterating) {
  std::mt19937_64 rng(3);
  const FrameMatrix truth = random_low_rank(rng, 30, 9, 2);
  const MsvdResult result = fill_msvd_detailed(truth);
  EXPECT_EQ(result.iterations, 0);
  EXPECT_TRUE(result.converged);
  testing::expect_observed_passthrough(truth, result.positions);
  EXPECT_EQ(fill_msvd(FrameMatrix(0, 6)).rows(), 0);
}

TEST(FillMsvd, IterationCapIsHonoured) {
  std::mt19937_64 rng(11);
  const FrameMatrix truth = random_low_rank(rng, 200, 3 * 10, 3);
  const FrameMatrix input = testing::apply_mask(truth, scattered(rng, 200, 10, 0.3));
  MsvdOptions options;
  options.max_iterations = 2;
  options.convergence_tolerance = 0.0;
  const MsvdResult result = fill_msvd_detailed(input, options);
  EXPECT_EQ(result.iterations, 2);
  EXPECT_FALSE(result.converged);
  EXPECT_GT(result.relative_change, 0.0);
}

// Energy rule on a matrix with known singular values: centred columns with norms 3, 2, 1 along
// orthogonal directions. Sum 6; tolerance 0.2 needs >= 4.8 -> d = 2; tolerance 0.5 -> d = 1;
// a tiny tolerance needs all of the nonzero ones -> d = 3.
TEST(FillMsvd, EnergyRuleChoosesSmallestSufficientRank) {
  FrameMatrix frames = FrameMatrix::Zero(8, 6);
  // Rows +-e scaled so that column norms of the centred matrix are 3, 2, 1 (columns 0, 1, 2).
  for (std::ptrdiff_t row = 0; row < 8; ++row) {
    const double sign = (row % 2 == 0) ? 1.0 : -1.0;
    if (row < 2) frames(row, 0) = sign * 3.0 / std::sqrt(2.0);
    if (row >= 2 && row < 4) frames(row, 1) = sign * 2.0 / std::sqrt(2.0);
    if (row >= 4 && row < 6) frames(row, 2) = sign * 1.0 / std::sqrt(2.0);
  }
  frames.row(7).tail(3).setConstant(kNaN);  // marker 1 missing in a frame where all is zero
  MsvdOptions options;
  options.max_iterations = 1;
  options.energy_tolerance = 0.2;
  EXPECT_EQ(fill_msvd_detailed(frames, options).rank, 2);
  options.energy_tolerance = 0.5;
  EXPECT_EQ(fill_msvd_detailed(frames, options).rank, 1);
  options.energy_tolerance = 1e-9;
  EXPECT_EQ(fill_msvd_detailed(frames, options).rank, 3);
}

}  // namespace
}  // namespace markerfill::engine::baselines
