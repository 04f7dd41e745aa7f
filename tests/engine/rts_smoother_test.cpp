#include "markerfill/engine/rts_smoother.hpp"

#include <gtest/gtest.h>

namespace markerfill::engine {
namespace {

// One marker, one component along x, Q = 1, σ_R = 1, P⁻_0 = 1, observations x = 1 then 2.
// By hand: P⁺_0 = 1/2, x⁺_0 = 1/2; P⁻_1 = 3/2, P⁺_1 = 3/5, x⁺_1 = 1/2 + 3/5·(2 − 1/2) = 1.4;
// J_0 = (1/2)/(3/2) = 1/3, x̂_0 = 1/2 + (1/3)(1.4 − 1/2) = 0.8, P̂_0 = 1/2 + (1/9)(3/5 − 3/2) = 0.4.
TEST(RtsSmoother, ScalarRandomWalkHandChecked) {
  auto model = std::make_shared<SubspaceModel>();
  model->mean = Vector::Zero(3);
  model->basis = Matrix::Zero(3, 1);
  model->basis(0, 0) = 1.0;
  model->component_variance = Vector::Ones(1);
  model->Q = Matrix::Ones(1, 1);
  model->sigma_r = 1.0;
  model->residual_variance = Vector::Zero(3);
  model->active_markers = {1};
  SubspaceKalmanFilter filter(model);
  Vector y0(3), y1(3);
  y0 << 1, 0, 0;
  y1 << 2, 0, 0;
  std::vector<FilterStep> steps{filter.step(y0), filter.step(y1)};
  EXPECT_NEAR(steps[0].x_post(0), 0.5, 1e-14);
  EXPECT_NEAR(steps[0].matrices->P_post(0, 0), 0.5, 1e-14);
  EXPECT_NEAR(steps[1].x_post(0), 1.4, 1e-14);
  EXPECT_NEAR(steps[1].matrices->P_post(0, 0), 0.6, 1e-14);
  EXPECT_NEAR(steps[0].matrices->J(0, 0), 1.0 / 3.0, 1e-14);

  const SmoothedTrial s = rts_smooth(steps, {Matrix::Ones(1, 1), Matrix::Ones(1, 1)});
  EXPECT_NEAR(s.x[1](0), 1.4, 1e-14);
  EXPECT_NEAR(s.x[0](0), 0.8, 1e-14);
  EXPECT_NEAR(s.variance[1](0), 0.6, 1e-14);
  EXPECT_NEAR(s.variance[0](0), 0.4, 1e-14);
}

}  // namespace
}  // namespace markerfill::engine
