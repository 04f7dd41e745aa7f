#pragma once

#include <Eigen/Eigenvalues>
#include <optional>

#include "markerfill/engine/types.hpp"

namespace markerfill::engine {

// Eigen-decomposition of a symmetric n × n matrix when only the leading eigenvectors are needed.
// Large matrices are reduced to tridiagonal form once (Householder, 4/3·n³) and give every
// eigenvalue from it; leading_vectors(k) then computes just k vectors: inverse iteration on the
// tridiagonal matrix with re-orthogonalisation inside clusters of close eigenvalues, a
// Rayleigh–Ritz step, the back-transformation (O(n²·k)). The full QR solver, which accumulates
// all n vectors (several times the cost of the reduction alone: docs/streaming.md, "Model
// fits"), is used for n ≤ small_matrix and whenever a computed vector fails its residual check.
class SymmetricEigen {
 public:
  // Below this size the full solver is used: a few ms, and models of up to 64 markers stay
  // bit-identical to a full decomposition.
  static constexpr Eigen::Index small_matrix = 192;

  // `a` must outlive this object.
  explicit SymmetricEigen(const Matrix& a);

  // All eigenvalues, descending.
  [[nodiscard]] const Vector& values() const { return values_; }
  // n × k orthonormal eigenvectors of values()(0..k-1), in that order.
  [[nodiscard]] Matrix leading_vectors(Eigen::Index k) const;

 private:
  void solve_full() const;

  const Matrix& a_;
  mutable Vector values_;
  std::optional<Eigen::Tridiagonalization<Matrix>> tridiagonal_;
  mutable std::optional<Matrix> full_vectors_;  // descending order
};

}  // namespace markerfill::engine
