#include "markerfill/engine/subspace_model.hpp"

#include <gtest/gtest.h>

#include "synthetic.hpp"

namespace markerfill::engine {
namespace {

TEST(RankRule, HandChecked) {
  Vector s(4);
  s << 5, 3, 1, 1;                            // sum 10
  EXPECT_EQ(rank_for_tolerance(s, 0.25), 2);  // needs >= 7.5: 5 + 3 = 8
  EXPECT_EQ(rank_for_tolerance(s, 0.2), 2);   // needs >= 8
  EXPECT_EQ(rank_for_tolerance(s, 0.15), 3);  // needs >= 8.5: 9
  EXPECT_EQ(rank_for_tolerance(s, 0.05), 4);  // needs >= 9.5
  EXPECT_EQ(rank_for_tolerance(s, 0.0), 4);
}

Matrix projector(const SubspaceModel& m) {
  return m.basis * m.basis.transpose();
}

TEST(SubspaceModel, RecoversExactLowRankSubspace) {
  for (unsigned seed = 1; seed <= 5; ++seed) {
    const Eigen::Index rank = 2 + seed % 3;
    const FrameMatrix y = testing::low_rank_motion(400, 8, rank, 0.0, seed);
    ModelOptions options;
    options.tol = 1e-9;
    options.max_rank = 10;
    const std::optional<SubspaceModel> model = fit_subspace(y, options);
    ASSERT_TRUE(model);
    EXPECT_EQ(model->training_source, "complete frames");
    // Orthonormal basis.
    const Matrix gram = model->basis.transpose() * model->basis;
    EXPECT_TRUE(gram.isApprox(Matrix::Identity(gram.rows(), gram.cols()), 1e-9));
    // Every frame is reproduced by its projection.
    for (Eigen::Index t = 0; t < y.rows(); t += 37) {
      const Vector centred = y.row(t).transpose() - model->mean;
      const Vector residual = centred - projector(*model) * centred;
      EXPECT_LT(residual.norm(), 1e-6 * (1.0 + centred.norm()));
    }
  }
}

TEST(SubspaceModel, StatsAndFramesAgreeOnCompleteTrials) {
  const FrameMatrix y = testing::low_rank_motion(300, 6, 3, 2.0, 7);
  TrainingStats stats(y.cols());
  for (Eigen::Index t = 0; t < y.rows(); ++t) stats.add(y.row(t).transpose());
  ModelOptions options;
  options.rank = 3;
  const std::optional<SubspaceModel> a = fit_subspace(stats, options);
  const std::optional<SubspaceModel> b = fit_subspace(y, options);
  ASSERT_TRUE(a && b);
  EXPECT_TRUE(a->mean.isApprox(b->mean, 1e-9));
  EXPECT_TRUE(projector(*a).isApprox(projector(*b), 1e-7));
  EXPECT_TRUE(a->Q.isApprox(b->Q, 1e-7));
}

TEST(SubspaceModel, NeverObservedMarkerIsInactiveAndHarmless) {
  FrameMatrix y = testing::low_rank_motion(300, 6, 3, 1.0, 3);
  FrameMatrix with_dead(y.rows(), y.cols() + 3);
  with_dead << y, FrameMatrix::Constant(y.rows(), 3, std::nan(""));
  ModelOptions options;
  options.rank = 3;
  const std::optional<SubspaceModel> reference = fit_subspace(y, options);
  const std::optional<SubspaceModel> model = fit_subspace(with_dead, options);
  ASSERT_TRUE(reference && model);
  ASSERT_EQ(model->active_markers.size(), 7U);
  EXPECT_EQ(model->active_markers[6], 0);
  EXPECT_EQ(model->active_marker_count(), 6);
  EXPECT_TRUE(model->basis.bottomRows(3).isZero());
  EXPECT_TRUE(model->mean.head(18).isApprox(reference->mean, 1e-12));
  EXPECT_TRUE(projector(*model).topLeftCorner(18, 18).isApprox(projector(*reference), 1e-9));
}

TEST(SubspaceModel, EmFitsTrialWithoutCompleteFrames) {
  // Every frame misses one marker (round robin): no complete frame, the published method fails.
  const FrameMatrix truth = testing::low_rank_motion(600, 8, 3, 0.5, 11);
  FrameMatrix y = truth;
  for (Eigen::Index t = 0; t < y.rows(); ++t)
    y.row(t).segment(3 * (t % 8), 3).setConstant(std::nan(""));
  ModelOptions options;
  options.rank = 3;
  options.training = TrainingFrames::complete_only;
  EXPECT_FALSE(fit_subspace(y, options));
  options.training = TrainingFrames::automatic;
  const std::optional<SubspaceModel> model = fit_subspace(y, options);
  ASSERT_TRUE(model);
  EXPECT_EQ(model->training_source, "EM");
  // The learned subspace holds the true frames.
  double worst = 0;
  for (Eigen::Index t = 0; t < truth.rows(); t += 13) {
    const Vector centred = truth.row(t).transpose() - model->mean;
    const Vector residual = centred - projector(*model) * centred;
    worst = std::max(worst, residual.norm() / std::sqrt(static_cast<double>(centred.size())));
  }
  EXPECT_LT(worst, 3.0 * 0.5);
}

}  // namespace
}  // namespace markerfill::engine
