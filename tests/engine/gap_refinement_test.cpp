#include "markerfill/engine/gap_refinement.hpp"

#include <gtest/gtest.h>

#include "markerfill/engine/cubic_spline.hpp"
#include "synthetic.hpp"

namespace markerfill::engine {
namespace {

std::vector<SampleState> states_for(const FrameMatrix& y) {
  const Eigen::Index N = y.cols() / 3;
  std::vector<SampleState> states(static_cast<std::size_t>(y.rows() * N));
  for (Eigen::Index t = 0; t < y.rows(); ++t) {
    for (Eigen::Index k = 0; k < N; ++k) {
      states[static_cast<std::size_t>(t * N + k)] =
          marker_observed(y, t, k) ? SampleState::observed : SampleState::filled;
    }
  }
  return states;
}

// Law: a model estimate off by a constant (or linearly drifting) offset on the gap marker is
// corrected exactly by the boundary residual correction, for many gap positions and lengths.
TEST(GapRefinement, BoundaryCorrectionRemovesSmoothModelBias) {
  for (unsigned seed = 1; seed <= 6; ++seed) {
    const FrameMatrix truth = testing::low_rank_motion(200, 5, 3, 0.0, seed);
    FrameMatrix y = truth;
    const Eigen::Index marker = seed % 5;
    const Eigen::Index start = 20 + 10 * seed;
    const Eigen::Index length = 5 + 7 * seed;
    testing::punch_gap(y, marker, start, length);
    FrameMatrix estimate = truth;
    for (Eigen::Index t = 0; t < truth.rows(); ++t) {
      const double drift = 3.0 + 0.05 * static_cast<double>(t);  // mm, linear in time
      estimate.row(t).segment(3 * marker, 3).array() += drift;
    }
    FrameMatrix positions = y;
    for (Eigen::Index t = start; t < start + length; ++t) {
      positions.row(t).segment(3 * marker, 3) = estimate.row(t).segment(3 * marker, 3);
    }
    RefineOptions options;
    options.spline_blend = false;
    options.slope_damping_frames = 1e9;  // keep the full boundary slopes
    const Vector model_error = Vector::Ones(5);
    refine_gaps(y, estimate, model_error, states_for(y), options, positions);
    const double error = (positions - truth).cwiseAbs().maxCoeff();
    EXPECT_LT(error, 1e-9) << "seed " << seed;
  }
}

// When the model is known to be far worse than the spline, a short gap takes the spline.
TEST(GapRefinement, ShortGapsFollowTheSplineWhenTheModelIsPoor) {
  const FrameMatrix truth = testing::low_rank_motion(300, 4, 2, 0.0, 3);
  FrameMatrix y = truth;
  testing::punch_gap(y, 2, 150, 8);
  FrameMatrix estimate = truth;
  estimate.col(6).array() += 50.0 * (Eigen::ArrayXd::LinSpaced(300, 0, 40).sin());  // jittery model
  FrameMatrix positions = y;
  for (Eigen::Index t = 150; t < 158; ++t)
    positions.row(t).segment(6, 3) = estimate.row(t).segment(6, 3);
  RefineOptions options;
  options.boundary_correction = false;
  Vector model_error = Vector::Ones(4);
  model_error(2) = 1e6;
  refine_gaps(y, estimate, model_error, states_for(y), options, positions);
  const FrameMatrix spline = fill_cubic_spline(y);
  for (Eigen::Index t = 150; t < 158; ++t) {
    EXPECT_LT((positions.row(t).segment(6, 3) - spline.row(t).segment(6, 3)).norm(), 1e-3);
  }
  // Observed samples are never touched.
  EXPECT_EQ(positions.row(149), y.row(149));
}

// Law: on exact low-rank data every marker is reconstructed from the others without error.
TEST(GapRefinement, LeaveOneOutErrorVanishesOnExactLowRankData) {
  const FrameMatrix y = testing::low_rank_motion(400, 8, 3, 0.0, 5);
  ModelOptions options;
  options.rank = 3;
  const Vector e = held_out_marker_error(y, options, 20);
  ASSERT_EQ(e.size(), 8);
  for (Eigen::Index k = 0; k < 8; ++k) EXPECT_LT(e(k), 1e-3) << k;
  // With noise the error is of the order of the noise.
  const FrameMatrix noisy = testing::low_rank_motion(400, 8, 3, 2.0, 5);
  const Vector en = held_out_marker_error(noisy, options, 20);
  for (Eigen::Index k = 0; k < 8; ++k) {
    EXPECT_GT(en(k), 0.5);
    EXPECT_LT(en(k), 4.0 * 2.0 * std::sqrt(3.0));
  }
}

}  // namespace
}  // namespace markerfill::engine
