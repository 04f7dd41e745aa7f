#include "markerfill/engine/kalman_filter.hpp"

#include <gtest/gtest.h>

#include <Eigen/LU>
#include <random>

#include "synthetic.hpp"

namespace markerfill::engine {
namespace {

Matrix random_spd(Eigen::Index d, std::mt19937& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Matrix A(d, d);
  for (Eigen::Index i = 0; i < d; ++i)
    for (Eigen::Index j = 0; j < d; ++j) A(i, j) = normal(rng);
  return A * A.transpose() + 0.1 * Matrix::Identity(d, d);
}

// Law: the information-form update equals the textbook covariance form
//   K = P⁻Hᵀ(HP⁻Hᵀ + R)⁻¹, x⁺ = x⁻ + K(z − Hx⁻), P⁺ = (I − KH)P⁻,
// on random problems of many sizes.
TEST(InformationUpdate, EqualsTextbookCovarianceForm) {
  std::mt19937 rng(42);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (int trial = 0; trial < 60; ++trial) {
    const Eigen::Index d = 1 + trial % 9;
    const Eigen::Index m = 1 + (trial * 7) % 23;
    const double r = std::pow(10.0, -3.0 + (trial % 5));
    const Matrix P = random_spd(d, rng);
    Matrix H(m, d);
    for (Eigen::Index i = 0; i < m; ++i)
      for (Eigen::Index j = 0; j < d; ++j) H(i, j) = normal(rng);
    Vector x(d), z(m);
    for (Eigen::Index j = 0; j < d; ++j) x(j) = normal(rng);
    for (Eigen::Index i = 0; i < m; ++i) z(i) = normal(rng);

    const Matrix Sinn = H * P * H.transpose() + r * Matrix::Identity(m, m);
    const Matrix K = P * H.transpose() * Sinn.inverse();
    const Vector x_text = x + K * (z - H * x);
    // Joseph form: the numerically honest way to evaluate the textbook covariance.
    const Matrix IKH = Matrix::Identity(d, d) - K * H;
    const Matrix P_text = IKH * P * IKH.transpose() + r * K * K.transpose();

    const Matrix S = H.transpose() * H / r;
    const Vector b = H.transpose() * z / r;
    Matrix P_info;
    Vector x_info;
    const Eigen::LLT<Matrix> llt(P);
    information_update(P, llt, S, b, x, P_info, x_info);
    // Both forms carry rounding of order eps·cond; compare on the scale of the prior.
    EXPECT_LE((P_info - P_text).norm(), 1e-9 * P.norm()) << "trial " << trial;
    EXPECT_LE((x_info - x_text).norm(), 1e-8 * (1 + x_text.norm())) << "trial " << trial;
    EXPECT_TRUE(P_info.isApprox(P_info.transpose(), 1e-14));
  }
}

std::shared_ptr<const SubspaceModel> model_for(const FrameMatrix& y, Eigen::Index rank) {
  ModelOptions options;
  options.rank = rank;
  return std::make_shared<const SubspaceModel>(*fit_subspace(y, options));
}

TEST(SubspaceKalmanFilter, InformationMatrixBothWaysAgree) {
  const FrameMatrix y = testing::low_rank_motion(200, 10, 4, 1.0, 5);
  const auto model = model_for(y, 4);
  SubspaceKalmanFilter filter(model);
  for (int missing = 0; missing <= 10; ++missing) {
    std::vector<std::uint8_t> mask(10, 1);
    for (int k = 0; k < missing; ++k) mask[static_cast<std::size_t>((k * 3) % 10)] = 0;
    Matrix direct = Matrix::Zero(4, 4);
    for (Eigen::Index k = 0; k < 10; ++k) {
      if (mask[static_cast<std::size_t>(k)] == 0) continue;
      const Matrix rows = model->basis.middleRows(3 * k, 3);
      direct += rows.transpose() * rows;
    }
    direct /= model->sigma_r;
    EXPECT_TRUE(filter.information_matrix(mask).isApprox(direct, 1e-9) ||
                (direct.norm() == 0 && filter.information_matrix(mask).norm() < 1e-6));
  }
}

// A frame with no modelled marker observed coasts: finite state, flagged, covariance grows by Q.
TEST(SubspaceKalmanFilter, CoastsThroughBlackout) {
  const FrameMatrix y = testing::low_rank_motion(100, 6, 3, 1.0, 9);
  const auto model = model_for(y, 3);
  SubspaceKalmanFilter filter(model);
  FilterStep last;
  for (Eigen::Index t = 0; t < 50; ++t) last = filter.step(y.row(t).transpose());
  EXPECT_FALSE(last.coasted);
  const Vector blank = Vector::Constant(18, std::nan(""));
  const FilterStep coast = filter.step(blank);
  EXPECT_TRUE(coast.coasted);
  EXPECT_TRUE(coast.x_post.allFinite());
  EXPECT_TRUE(coast.x_post.isApprox(last.x_post));
  EXPECT_TRUE(coast.matrices->P_post.isApprox(last.matrices->P_post + model->Q, 1e-12));
}

// Steady state: with a fixed mask the covariances converge and are then shared; the shared
// result equals an unshared recursion.
TEST(SubspaceKalmanFilter, SteadyStateSharingMatchesFullRecursion) {
  const FrameMatrix y = testing::low_rank_motion(300, 6, 3, 1.0, 13);
  const auto model = model_for(y, 3);
  SubspaceKalmanFilter filter(model);
  Matrix P = model->component_variance.asDiagonal();
  Vector x = Vector::Zero(3);
  const std::vector<std::uint8_t> mask(6, 1);
  const Matrix S = filter.information_matrix(mask);
  for (Eigen::Index t = 0; t < y.rows(); ++t) {
    const FilterStep step = filter.step(y.row(t).transpose());
    const Matrix P_prior = t == 0 ? P : Matrix(P + model->Q);
    const Vector z = y.row(t).transpose() - model->mean;
    const Vector b = model->basis.transpose() * z / model->sigma_r;
    Matrix P_post;
    Vector x_post;
    information_update(P_prior, Eigen::LLT<Matrix>(P_prior), S, b, x, P_post, x_post);
    P = P_post;
    x = x_post;
    ASSERT_TRUE(step.x_post.isApprox(x, 1e-8)) << t;
  }
  EXPECT_GT(filter.steady_state_steps(), y.rows() / 2);
}

}  // namespace
}  // namespace markerfill::engine
