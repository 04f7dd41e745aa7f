#include "markerfill/engine/symmetric_eigen.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace markerfill::engine {
namespace {

// LU factorisation with partial pivoting of the tridiagonal matrix T − σI (the scheme of
// LAPACK's dgttrf: L unit lower bidiagonal, U with two superdiagonals), then solves with it.
class TridiagonalLu {
 public:
  TridiagonalLu(const Vector& diag, const Vector& off, double shift, double tiny)
      : n_(diag.size()),
        dl_(off),
        d_(diag.array() - shift),
        du_(off),
        du2_(Vector::Zero(std::max<Eigen::Index>(n_ - 2, 0))),
        swapped_(static_cast<std::size_t>(std::max<Eigen::Index>(n_ - 1, 0)), 0) {
    for (Eigen::Index i = 0; i + 1 < n_; ++i) {
      if (std::abs(d_(i)) >= std::abs(dl_(i))) {
        if (d_(i) != 0.0) {
          const double fact = dl_(i) / d_(i);
          dl_(i) = fact;
          d_(i + 1) -= fact * du_(i);
        }
      } else {
        const double fact = d_(i) / dl_(i);
        d_(i) = dl_(i);
        dl_(i) = fact;
        const double temp = du_(i);
        du_(i) = d_(i + 1);
        d_(i + 1) = temp - fact * d_(i + 1);
        if (i + 2 < n_) {
          du2_(i) = du_(i + 1);
          du_(i + 1) = -fact * du_(i + 1);
        }
        swapped_[static_cast<std::size_t>(i)] = 1;
      }
    }
    // A singular pivot (σ is an eigenvalue to working precision) is nudged: inverse iteration
    // only needs a large, not an exact, solution.
    for (Eigen::Index i = 0; i < n_; ++i) {
      if (std::abs(d_(i)) < tiny) d_(i) = d_(i) < 0.0 ? -tiny : tiny;
    }
  }

  void solve(Vector& b) const {
    for (Eigen::Index i = 0; i + 1 < n_; ++i) {
      if (swapped_[static_cast<std::size_t>(i)] == 0) {
        b(i + 1) -= dl_(i) * b(i);
      } else {
        const double temp = b(i);
        b(i) = b(i + 1);
        b(i + 1) = temp - dl_(i) * b(i);
      }
    }
    b(n_ - 1) /= d_(n_ - 1);
    if (n_ > 1) b(n_ - 2) = (b(n_ - 2) - du_(n_ - 2) * b(n_ - 1)) / d_(n_ - 2);
    for (Eigen::Index i = n_ - 3; i >= 0; --i) {
      b(i) = (b(i) - du_(i) * b(i + 1) - du2_(i) * b(i + 2)) / d_(i);
    }
  }

 private:
  Eigen::Index n_;
  Vector dl_, d_, du_, du2_;
  std::vector<std::uint8_t> swapped_;
};

// T·z for the tridiagonal T.
Vector tridiagonal_times(const Vector& diag, const Vector& off, const Vector& z) {
  const Eigen::Index n = diag.size();
  Vector out = diag.cwiseProduct(z);
  if (n > 1) {
    out.head(n - 1) += off.cwiseProduct(z.tail(n - 1));
    out.tail(n - 1) += off.cwiseProduct(z.head(n - 1));
  }
  return out;
}

}  // namespace

SymmetricEigen::SymmetricEigen(const Matrix& a) : a_(a) {
  const Eigen::Index n = a.rows();
  if (n > small_matrix) {
    tridiagonal_.emplace(a);
    Eigen::SelfAdjointEigenSolver<Matrix> values;
    values.computeFromTridiagonal(tridiagonal_->diagonal(), tridiagonal_->subDiagonal(),
                                  Eigen::EigenvaluesOnly);
    if (values.info() == Eigen::Success) {
      values_ = values.eigenvalues().reverse();
      return;
    }
    tridiagonal_.reset();
  }
  solve_full();
}

void SymmetricEigen::solve_full() const {
  const Eigen::SelfAdjointEigenSolver<Matrix> eig(a_);
  // A fallback keeps the values already reported (they may have chosen the rank).
  if (values_.size() != a_.rows()) values_ = eig.eigenvalues().reverse();
  full_vectors_ = eig.eigenvectors().rowwise().reverse();
}

Matrix SymmetricEigen::leading_vectors(Eigen::Index k) const {
  const Eigen::Index n = a_.rows();
  k = std::clamp<Eigen::Index>(k, 0, n);
  if (full_vectors_) return full_vectors_->leftCols(k);
  if (k == 0) return Matrix(n, 0);
  auto fallback = [&]() -> Matrix {
    solve_full();
    return full_vectors_->leftCols(k);
  };

  const Vector diag = tridiagonal_->diagonal();
  const Vector off = tridiagonal_->subDiagonal();
  double norm = diag.cwiseAbs().maxCoeff() + 2.0 * (n > 1 ? off.cwiseAbs().maxCoeff() : 0.0);
  if (!(norm > 0.0)) norm = 1.0;
  const double eps = std::numeric_limits<double>::epsilon();
  const double cluster_gap = 1e-3 * norm;  // vectors of closer eigenvalues are re-orthogonalised
  Matrix z(n, k);
  double previous_shift = std::numeric_limits<double>::infinity();
  for (Eigen::Index j = 0; j < k; ++j) {
    double shift = values_(j);
    // Equal eigenvalues get distinct shifts so the iterations do not converge to one vector.
    if (previous_shift - shift < 10.0 * eps * norm) shift = previous_shift - 10.0 * eps * norm;
    previous_shift = shift;
    const TridiagonalLu lu(diag, off, shift, eps * norm);
    Vector x(n);
    // Deterministic start with components in every direction.
    for (Eigen::Index i = 0; i < n; ++i) {
      x(i) = 1.0 + 0.5 * std::sin(0.7 * static_cast<double>(i) + 1.3 * static_cast<double>(j));
    }
    x.normalize();
    for (int iteration = 0; iteration < 5; ++iteration) {
      lu.solve(x);
      for (Eigen::Index p = j - 1; p >= 0 && values_(p) - values_(j) < cluster_gap; --p) {
        x -= z.col(p).dot(x) * z.col(p);
      }
      const double length = x.norm();
      if (!(length > 0.0) || !std::isfinite(length)) return fallback();
      x /= length;
      if (iteration >= 1 && length * eps * norm > 1e-3) break;  // strong growth: converged
    }
    z.col(j) = x;
  }
  // Rayleigh–Ritz on the computed block: orthonormal vectors and their Ritz values.
  const Eigen::HouseholderQR<Matrix> qr(z);
  Matrix basis = qr.householderQ() * Matrix::Identity(n, k);
  Matrix tz(n, k);
  for (Eigen::Index j = 0; j < k; ++j) tz.col(j) = tridiagonal_times(diag, off, basis.col(j));
  Matrix small = basis.transpose() * tz;
  small = (0.5 * (small + small.transpose())).eval();
  const Eigen::SelfAdjointEigenSolver<Matrix> ritz(small);
  const Matrix rotation = ritz.eigenvectors().rowwise().reverse();
  basis = basis * rotation;
  tz = tz * rotation;
  const Vector ritz_values = ritz.eigenvalues().reverse();
  for (Eigen::Index j = 0; j < k; ++j) {
    const double residual = (tz.col(j) - ritz_values(j) * basis.col(j)).norm();
    if (!(residual <= 1e-9 * norm) || !(std::abs(ritz_values(j) - values_(j)) <= 1e-9 * norm)) {
      return fallback();
    }
  }
  Matrix out = tridiagonal_->matrixQ() * basis;
  return out;
}

}  // namespace markerfill::engine
