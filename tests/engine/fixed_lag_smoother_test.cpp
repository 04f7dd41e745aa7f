#include "markerfill/engine/fixed_lag_smoother.hpp"

#include <gtest/gtest.h>

#include <deque>
#include <random>
#include <utility>

#include "markerfill/engine/rts_smoother.hpp"
#include "synthetic.hpp"

namespace markerfill::engine {
namespace {

struct Problem {
  std::shared_ptr<const SubspaceModel> model;
  std::vector<FilterStep> steps;
};

Problem make_problem(unsigned seed, Eigen::Index T, Eigen::Index markers) {
  FrameMatrix y = testing::low_rank_motion(T, markers, 3, 1.0, seed);
  ModelOptions options;
  options.rank = 3;
  Problem p;
  p.model = std::make_shared<const SubspaceModel>(*fit_subspace(y, options));
  std::mt19937 rng(seed);
  std::uniform_int_distribution<Eigen::Index> pick(0, markers - 1);
  for (int g = 0; g < 4; ++g) testing::punch_gap(y, pick(rng), pick(rng) * T / markers, T / 6);
  SubspaceKalmanFilter filter(p.model);
  for (Eigen::Index t = 0; t < T; ++t) p.steps.push_back(filter.step(y.row(t).transpose()));
  return p;
}

// Law: a lag at least as long as the trial gives the offline RTS estimate for the first frame,
// and, draining the window, for every frame; over seeds and sizes.
TEST(FixedLagSmoother, LongLagEqualsOfflineRts) {
  for (unsigned seed = 1; seed <= 5; ++seed) {
    const Eigen::Index T = 40 + 10 * seed;
    const Problem p = make_problem(seed, T, 5 + seed % 3);
    const std::vector<Matrix> all(static_cast<std::size_t>(T), Matrix::Identity(3, 3));
    const SmoothedTrial rts = rts_smooth(p.steps, all);
    FixedLagSmoother smoother(T - 1);
    for (const FilterStep& s : p.steps) smoother.push(s);
    ASSERT_TRUE(smoother.ready());
    const Matrix U = Matrix::Identity(3, 3);
    for (Eigen::Index t = 0; t < T; ++t) {
      const Vector x = smoother.oldest_state();
      const Vector& ref = rts.x[static_cast<std::size_t>(t)];
      ASSERT_LE((x - ref).norm(), 1e-9 * (1.0 + ref.norm())) << "seed " << seed << " t " << t;
      const Vector v = smoother.oldest_variance(U);
      const Vector ref_v = rts.variance[static_cast<std::size_t>(t)];
      ASSERT_LE((v - ref_v).norm(), 1e-9 * (1.0 + ref_v.norm())) << "seed " << seed << " t " << t;
      smoother.pop();
    }
    EXPECT_TRUE(smoother.empty());
  }
}

// Law: lag 0 returns the forward filter estimate.
TEST(FixedLagSmoother, ZeroLagEqualsForwardFilter) {
  const Problem p = make_problem(3, 60, 6);
  FixedLagSmoother smoother(0);
  const Matrix U = Matrix::Identity(3, 3);
  for (const FilterStep& s : p.steps) {
    smoother.push(s);
    ASSERT_TRUE(smoother.ready());
    EXPECT_EQ(smoother.oldest_state(), s.x_post);
    EXPECT_TRUE(smoother.oldest_variance(U).isApprox(s.matrices->P_post.diagonal()));
    smoother.pop();
  }
}

// Law: for an intermediate lag L, the output equals RTS run over frames 0..t+L only.
TEST(FixedLagSmoother, IntermediateLagEqualsTruncatedRts) {
  const Problem p = make_problem(8, 80, 6);
  const Eigen::Index L = 7;
  FixedLagSmoother smoother(L);
  std::size_t next_out = 0;
  for (std::size_t t = 0; t < p.steps.size(); ++t) {
    smoother.push(p.steps[t]);
    if (!smoother.ready()) continue;
    const std::vector<FilterStep> prefix(p.steps.begin(),
                                         p.steps.begin() + static_cast<std::ptrdiff_t>(t + 1));
    const Matrix U = p.model->basis.topRows(6).transpose();
    std::vector<Matrix> want(prefix.size());
    want[next_out] = U;
    const SmoothedTrial rts = rts_smooth(prefix, want);
    EXPECT_LE((smoother.oldest_state() - rts.x[next_out]).norm(),
              1e-9 * (1 + rts.x[next_out].norm()));
    const Vector v = smoother.oldest_variance(U);
    const Vector& ref = rts.variance[next_out];
    EXPECT_LE((v - ref).norm(), 1e-9 * (1 + ref.norm()));
    smoother.pop();
    ++next_out;
  }
}

// The textbook backward pass over the held steps (RTS, eqs. of the random walk):
// x̂_t = x⁺_t + J_t (x̂_{t+1} − x⁺_t),  P̂_t = P⁺_t + J_t (P̂_{t+1} − P⁻_{t+1}) J_tᵀ.
std::pair<Vector, Matrix> backward_pass(const std::deque<FilterStep>& held) {
  Vector x = held.back().x_post;
  Matrix P = held.back().matrices->P_post;
  for (std::size_t t = held.size() - 1; t-- > 0;) {
    const StepMatrices& m = *held[t].matrices;
    x = (held[t].x_post + m.J * (x - held[t].x_post)).eval();
    P = (m.P_post + m.J * (P - m.P_next_prior) * m.J.transpose()).eval();
  }
  return {x, P};
}

// Law: whatever the order of pushes and pops (windows that grow, shrink and stay put, as when a
// stream starts, a model swaps in and a stream drains) and whichever frames are marked as
// smoothed, the oldest estimate equals the backward pass over exactly the held steps; over
// seeds and lags.
TEST(FixedLagSmoother, AnyPushPopSequenceEqualsBackwardPassOverHeldSteps) {
  for (unsigned seed = 1; seed <= 6; ++seed) {
    const Eigen::Index T = 300;
    const Problem p = make_problem(seed, T, 6);
    // Rank 3: lags above 6 compose the backward maps, lag 4 walks the window.
    const Eigen::Index lag = seed % 3 == 0 ? 4 : 3 + 9 * static_cast<Eigen::Index>(seed);
    FixedLagSmoother smoother(lag);
    std::deque<FilterStep> held;
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> coin(0.0, 1.0);
    const Matrix U = p.model->basis.topRows(9).transpose();
    std::size_t next = 0;
    int checked = 0;
    bool gap = seed % 2 == 0;
    while (next < p.steps.size() || !held.empty()) {
      // Mostly the steady push-then-pop of a full window, with bursts of either.
      const bool filling = static_cast<Eigen::Index>(held.size()) <= lag;
      const bool push =
          next < p.steps.size() && (held.empty() || coin(rng) < (filling ? 0.9 : 0.5));
      if (push) {
        // Runs of frames with and without a gap: only the former are promised to be asked for,
        // but every frame is checked (the others take the backward-pass fallback).
        if (coin(rng) < 0.1) gap = !gap;
        smoother.push(p.steps[next], gap);
        held.push_back(p.steps[next]);
        ++next;
      } else {
        const auto [x, P] = backward_pass(held);
        ASSERT_LE((smoother.oldest_state() - x).norm(), 1e-9 * (1.0 + x.norm()))
            << "seed " << seed << " step " << next << " held " << held.size();
        const Vector v = smoother.oldest_variance(U);
        const Vector ref = (U.array() * (P * U).array()).colwise().sum().transpose();
        ASSERT_LE((v - ref).norm(), 1e-9 * (1.0 + ref.norm()))
            << "seed " << seed << " step " << next << " held " << held.size();
        ++checked;
        smoother.pop();
        held.pop_front();
      }
      ASSERT_EQ(smoother.size(), static_cast<Eigen::Index>(held.size()));
    }
    EXPECT_GT(checked, 250) << "seed " << seed;
    EXPECT_TRUE(smoother.empty());
  }
}

// Law: clear() forgets everything; the next window is smoothed as if new.
TEST(FixedLagSmoother, ClearStartsAFreshWindow) {
  const Problem p = make_problem(4, 120, 6);
  FixedLagSmoother smoother(10);
  for (std::size_t t = 0; t < 50; ++t) {
    smoother.push(p.steps[t]);
    if (smoother.ready()) smoother.pop();
  }
  smoother.clear();
  EXPECT_TRUE(smoother.empty());
  std::deque<FilterStep> held;
  for (std::size_t t = 50; t < 61; ++t) {
    smoother.push(p.steps[t]);
    held.push_back(p.steps[t]);
  }
  ASSERT_TRUE(smoother.ready());
  const auto [x, P] = backward_pass(held);
  EXPECT_LE((smoother.oldest_state() - x).norm(), 1e-9 * (1.0 + x.norm()));
}

}  // namespace
}  // namespace markerfill::engine
