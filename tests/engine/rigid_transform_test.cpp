#include "markerfill/engine/rigid_transform.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>

namespace markerfill::engine {
namespace {

Eigen::Matrix3d random_rotation(std::mt19937& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::Quaterniond q(normal(rng), normal(rng), normal(rng), normal(rng));
  q.normalize();
  return q.toRotationMatrix();
}

// Law: a point set moved rigidly is recovered exactly, for any rotation, size and weights.
TEST(RigidTransform, RecoversExactMotionOverSeedsAndSizes) {
  for (unsigned seed = 1; seed <= 50; ++seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> uniform(-500.0, 500.0);
    std::uniform_real_distribution<double> weight(0.1, 3.0);
    const int n = 3 + static_cast<int>(seed % 8);
    Eigen::Matrix3Xd from(3, n);
    Eigen::VectorXd w(n);
    for (int i = 0; i < n; ++i) {
      from.col(i) << uniform(rng), uniform(rng), uniform(rng);
      w(i) = weight(rng);
    }
    const Eigen::Matrix3d R = random_rotation(rng);
    const Eigen::Vector3d t(uniform(rng), uniform(rng), uniform(rng));
    const Eigen::Matrix3Xd to = (R * from).colwise() + t;
    const RigidTransform fit = fit_rigid(from, to, w);
    EXPECT_LT((fit.R - R).norm(), 1e-9) << "seed " << seed;
    EXPECT_LT((fit.t - t).norm(), 1e-6) << "seed " << seed;
    EXPECT_NEAR(fit.R.determinant(), 1.0, 1e-12);
  }
}

// Hand-checked: a 90° turn about z of the unit square's corners.
TEST(RigidTransform, QuarterTurnAboutZ) {
  Eigen::Matrix3Xd from(3, 4);
  from << 0, 1, 1, 0,  //
      0, 0, 1, 1,      //
      0, 0, 0, 0;
  Eigen::Matrix3Xd to(3, 4);
  to << 0, 0, -1, -1,  //
      0, 1, 1, 0,      //
      0, 0, 0, 0;
  const RigidTransform fit = fit_rigid(from, to, Eigen::VectorXd::Ones(4));
  Eigen::Matrix3d expected;
  expected << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  EXPECT_LT((fit.R - expected).norm(), 1e-12);
  EXPECT_LT(fit.t.norm(), 1e-12);
}

TEST(RigidTransform, FewOrCollinearPointsFallBackToTranslation) {
  Eigen::Matrix3Xd from(3, 2);
  from << 0, 10, 0, 0, 0, 0;
  Eigen::Matrix3Xd to = from.colwise() + Eigen::Vector3d(1, 2, 3);
  RigidTransform fit = fit_rigid(from, to, Eigen::VectorXd::Ones(2));
  EXPECT_TRUE(fit.R.isIdentity());
  EXPECT_LT((fit.t - Eigen::Vector3d(1, 2, 3)).norm(), 1e-12);

  Eigen::Matrix3Xd line(3, 4);
  line << 0, 1, 2, 3, 0, 0, 0, 0, 0, 0, 0, 0;
  fit = fit_rigid(line, line.colwise() + Eigen::Vector3d(5, 0, 0), Eigen::VectorXd::Ones(4));
  EXPECT_TRUE(fit.R.isIdentity());
  EXPECT_NEAR(fit.t(0), 5.0, 1e-12);
}

TEST(RigidTransform, ZeroWeightsGiveIdentity) {
  const Eigen::Matrix3Xd p = Eigen::Matrix3Xd::Random(3, 5);
  const RigidTransform fit = fit_rigid(p, p, Eigen::VectorXd::Zero(5));
  EXPECT_TRUE(fit.R.isIdentity());
  EXPECT_TRUE(fit.t.isZero());
}

}  // namespace
}  // namespace markerfill::engine
