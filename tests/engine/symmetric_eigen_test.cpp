#include "markerfill/engine/symmetric_eigen.hpp"

#include <gtest/gtest.h>

#include <Eigen/QR>
#include <random>

namespace markerfill::engine {
namespace {

// A symmetric matrix with the given spectrum in a random orthonormal basis.
Matrix with_spectrum(const Vector& spectrum, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal;
  const Eigen::Index n = spectrum.size();
  Matrix g(n, n);
  for (Eigen::Index j = 0; j < n; ++j) {
    for (Eigen::Index i = 0; i < n; ++i) g(i, j) = normal(rng);
  }
  const Eigen::HouseholderQR<Matrix> qr(g);
  const Matrix q = qr.householderQ();
  Matrix a = q * spectrum.asDiagonal() * q.transpose();
  return 0.5 * (a + a.transpose());
}

// Laws over sizes above the small-matrix switch and spectra with decay, clusters and exact
// repeats: values equal the full solver's, vectors are orthonormal eigenvectors, and the span of
// the leading k equals the full solver's wherever the k-th gap is clear.
TEST(SymmetricEigen, MatchesFullSolver) {
  for (unsigned seed = 1; seed <= 6; ++seed) {
    const Eigen::Index n = SymmetricEigen::small_matrix + 20 + 37 * seed;
    Vector spectrum(n);
    for (Eigen::Index i = 0; i < n; ++i)
      spectrum(i) = 1e4 * std::exp(-0.05 * static_cast<double>(i));
    if (seed % 2 == 0) {
      for (Eigen::Index i = 3; i < 9; ++i) spectrum(i) = spectrum(3);  // exact repeats
      for (Eigen::Index i = 12; i < 16; ++i)
        spectrum(i) = spectrum(12) * (1.0 + 1e-9 * i);  // cluster
    }
    const Matrix a = with_spectrum(spectrum, seed);
    const Eigen::SelfAdjointEigenSolver<Matrix> reference(a);
    const Vector expected = reference.eigenvalues().reverse();
    const SymmetricEigen eig(a);
    ASSERT_EQ(eig.values().size(), n);
    EXPECT_LE((eig.values() - expected).cwiseAbs().maxCoeff(), 1e-9 * expected(0));
    for (const Eigen::Index k : {Eigen::Index{1}, Eigen::Index{10}, Eigen::Index{30}}) {
      const Matrix v = eig.leading_vectors(k);
      ASSERT_EQ(v.cols(), k);
      EXPECT_LE((v.transpose() * v - Matrix::Identity(k, k)).cwiseAbs().maxCoeff(), 1e-10);
      const Matrix residual = a * v - v * eig.values().head(k).asDiagonal();
      EXPECT_LE(residual.colwise().norm().maxCoeff(), 1e-8 * expected(0))
          << "n " << n << " k " << k;
      const Matrix reference_vectors = reference.eigenvectors().rowwise().reverse().leftCols(k);
      const Matrix difference =
          v * v.transpose() - reference_vectors * reference_vectors.transpose();
      EXPECT_LE(difference.norm(), 1e-6) << "n " << n << " k " << k;
    }
  }
}

TEST(SymmetricEigen, SmallMatricesAreTheFullSolver) {
  const Eigen::Index n = 40;
  Vector spectrum = Vector::LinSpaced(n, 1.0, 100.0);
  const Matrix a = with_spectrum(spectrum, 3);
  const Eigen::SelfAdjointEigenSolver<Matrix> reference(a);
  const SymmetricEigen eig(a);
  EXPECT_EQ(eig.values(), reference.eigenvalues().reverse());
  EXPECT_EQ(eig.leading_vectors(5), reference.eigenvectors().rowwise().reverse().leftCols(5));
}

}  // namespace
}  // namespace markerfill::engine
