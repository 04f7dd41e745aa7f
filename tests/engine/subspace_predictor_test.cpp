#include "markerfill/engine/subspace_predictor.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <cmath>
#include <thread>

#include "markerfill/engine/gap_refinement.hpp"
#include "markerfill/engine/offline_filler.hpp"
#include "synthetic.hpp"

namespace markerfill::engine {
namespace {

double max_abs_difference(const FrameMatrix& a, const FrameMatrix& b) {
  double worst = 0.0;
  for (Eigen::Index i = 0; i < a.rows(); ++i) {
    for (Eigen::Index j = 0; j < a.cols(); ++j) {
      if (std::isnan(a(i, j)) && std::isnan(b(i, j))) continue;
      worst = std::max(worst, std::abs(a(i, j) - b(i, j)));
      if (std::isnan(a(i, j)) != std::isnan(b(i, j))) return INFINITY;
    }
  }
  return worst;
}

// Law: the smoother run only over windows around the gaps (a few complete frames beyond them)
// gives the full pass's positions, 1σ and states, over seeds, gap layouts and margins.
TEST(SubspacePredictor, WindowedSmootherEqualsTheFullPass) {
  for (unsigned seed = 1; seed <= 5; ++seed) {
    const FrameMatrix truth = testing::low_rank_motion(700, 8, 4, 0.3, seed);
    FrameMatrix y = truth;
    testing::punch_gap(y, seed % 8, 100, 40 + 10 * seed);
    testing::punch_gap(y, (seed + 3) % 8, 120, 30);  // overlapping: one window
    testing::punch_gap(y, (seed + 1) % 8, 400, 25);
    testing::punch_gap(y, (seed + 5) % 8, 0, 15);  // at the trial's start
    testing::punch_gap(y, seed % 8, 680, 20);      // at the end
    ModelOptions model_options;
    model_options.rank = 4;
    const std::shared_ptr<const SubspaceModel> model =
        std::make_shared<const SubspaceModel>(*fit_subspace(y, model_options));
    const Vector error = Vector::Constant(8, 1.0);
    RefineOptions refine;
    refine.spline_blend = false;  // as the fused fill (the spline is a predictor of its own)
    const SubspacePredictor full(y, model, error, refine, OutputOptions{}, true, false);
    for (Eigen::Index margin : {8, 16}) {
      const SubspacePredictor windowed(y, model, error, refine, OutputOptions{}, true, true, {},
                                       margin);
      const FillResult a = full.result(y);
      const FillResult b = windowed.result(y);
      EXPECT_LT(max_abs_difference(a.positions, b.positions), 1e-6) << seed << " " << margin;
      EXPECT_LT(max_abs_difference(a.sd, b.sd), 1e-6) << seed << " " << margin;
      EXPECT_EQ(a.states, b.states);
      EXPECT_EQ(full.report().filled_samples, windowed.report().filled_samples);
      for (const Gap& gap : find_gaps(y)) {
        const std::optional<GapPrediction> p = full.predict(gap);
        const std::optional<GapPrediction> q = windowed.predict(gap);
        ASSERT_EQ(p.has_value(), q.has_value());
        if (p) {
          EXPECT_LT((p->positions - q->positions).cwiseAbs().maxCoeff(), 1e-6);
        }
      }
    }
  }
}

// Windows reach `margin` complete frames beyond each gap, never cut a gap, and merge.
TEST(SubspacePredictor, WindowsHoldTheirGapsAndEnoughCompleteFrames) {
  FrameMatrix y = testing::low_rank_motion(300, 4, 2, 0.0, 3);
  testing::punch_gap(y, 0, 50, 20);
  testing::punch_gap(y, 1, 72, 10);  // 2 complete frames after the first: merged
  testing::punch_gap(y, 2, 200, 5);
  ModelOptions model_options;
  model_options.rank = 2;
  const SubspaceModel model = *fit_subspace(y, model_options);
  const auto windows = smoothing_windows(y, model, find_gaps(y), 4);
  ASSERT_EQ(windows.size(), 2U);
  EXPECT_EQ(windows[0].first, 46);
  EXPECT_EQ(windows[0].second, 86);  // 4 complete frames after frame 82, counting 70–71 too
  EXPECT_EQ(windows[1].first, 196);
  EXPECT_EQ(windows[1].second, 209);
}

// truncate_rank of a wide fit is the fit at the smaller rank.
TEST(SubspacePredictor, TruncatedModelEqualsTheFitAtThatRank) {
  for (unsigned seed = 1; seed <= 4; ++seed) {
    FrameMatrix y = testing::low_rank_motion(500, 7, 5, 0.5, seed);
    testing::punch_gap(y, 2, 100, 30);
    ModelOptions wide;
    wide.rank = 9;
    const SubspaceModel full = *fit_subspace(y, wide);
    for (Eigen::Index d : {1, 4, 8}) {
      ModelOptions narrow = wide;
      narrow.rank = d;
      const SubspaceModel direct = *fit_subspace(y, narrow);
      const SubspaceModel cut = truncate_rank(full, d);
      ASSERT_EQ(cut.rank(), d);
      // Eigenvectors are defined up to sign: compare the projectors.
      const Matrix P1 = direct.basis * direct.basis.transpose();
      const Matrix P2 = cut.basis * cut.basis.transpose();
      EXPECT_LT((P1 - P2).cwiseAbs().maxCoeff(), 1e-9);
      EXPECT_LT((direct.component_variance - cut.component_variance).cwiseAbs().maxCoeff(),
                1e-9 * direct.component_variance.maxCoeff());
      EXPECT_LT((direct.residual_variance - cut.residual_variance).cwiseAbs().maxCoeff(),
                1e-7 * std::max(1.0, direct.residual_variance.maxCoeff()));
      EXPECT_LT((direct.Q.diagonal() - cut.Q.diagonal()).cwiseAbs().maxCoeff(),
                1e-9 * direct.Q.diagonal().maxCoeff());
    }
  }
}

// The Woodbury form of leave-one-marker-out equals solving each marker's system directly.
TEST(SubspacePredictor, LeaveOneMarkerOutMatchesTheDirectSolve) {
  const FrameMatrix y = testing::low_rank_motion(400, 6, 3, 1.0, 8);
  ModelOptions options;
  options.rank = 3;
  const SubspaceModel model = *fit_subspace(y, options);
  std::vector<Eigen::Index> rows;
  for (Eigen::Index t = 0; t < 400; t += 7) rows.push_back(t);
  const Vector fast = leave_one_out_marker_error(model, y, rows);
  const double noise = std::max(model.sigma_r, model.residual_variance.mean());
  Matrix gram = model.basis.transpose() * model.basis;
  gram.diagonal() += noise * model.component_variance.cwiseInverse();
  for (Eigen::Index k = 0; k < 6; ++k) {
    const Matrix Ck = model.basis.middleRows(3 * k, 3);
    const Matrix G = gram - Ck.transpose() * Ck;
    double sq = 0.0;
    for (Eigen::Index t : rows) {
      const Vector c = y.row(t).transpose() - model.mean;
      const Vector x =
          G.ldlt().solve(model.basis.transpose() * c - Ck.transpose() * c.segment(3 * k, 3));
      sq += (Ck * x - c.segment(3 * k, 3)).squaredNorm();
    }
    const double direct = std::sqrt(sq / static_cast<double>(rows.size()));
    EXPECT_NEAR(fast(k), direct, 1e-9 * std::max(1.0, direct)) << k;
  }
}

// The fill through a threaded task runner (windows smoothed and gaps fused in parallel) is the
// serial fill, bit for bit.
TEST(SubspacePredictor, ThreadedTaskRunnerGivesTheSerialFill) {
  FrameMatrix y = testing::low_rank_motion(1800, 8, 4, 0.3, 11);
  testing::punch_gap(y, 1, 200, 60);
  testing::punch_gap(y, 5, 500, 40);
  testing::punch_gap(y, 2, 520, 30);
  testing::punch_gap(y, 6, 900, 50);
  testing::punch_gap(y, 3, 1300, 45);
  testing::punch_gap(y, 7, 1600, 25);
  FillOptions serial;
  FillOptions threaded;
  threaded.run_tasks = [](const std::vector<std::function<void()>>& tasks) {
    std::vector<std::thread> threads;
    for (std::size_t i = 1; i < tasks.size(); ++i) threads.emplace_back(tasks[i]);
    tasks.front()();
    for (std::thread& t : threads) t.join();
  };
  const FillResult a = fill_offline(y, serial);
  const FillResult b = fill_offline(y, threaded);
  EXPECT_EQ(max_abs_difference(a.positions, b.positions), 0.0);
  EXPECT_EQ(max_abs_difference(a.sd, b.sd), 0.0);
  EXPECT_EQ(a.states, b.states);
  EXPECT_EQ(a.predictors, b.predictors);
}

}  // namespace
}  // namespace markerfill::engine
