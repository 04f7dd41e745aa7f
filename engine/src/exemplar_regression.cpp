#include "exemplar_regression.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <numeric>

namespace markerfill::engine::detail {

void standardise(const Matrix& raw, ExemplarLibrary& library) {
  const double S = static_cast<double>(std::max<Eigen::Index>(1, raw.rows()));
  library.centre = raw.colwise().mean();
  const Eigen::RowVectorXd sd =
      ((raw.rowwise() - library.centre).colwise().squaredNorm() / S).cwiseSqrt();
  library.scale = (sd.array() + 1e-6).inverse().matrix();
  const Matrix standard =
      (raw.rowwise() - library.centre).array().rowwise() * library.scale.array();
  // The scan reads one description per library frame: store them as columns.
  library.descriptions = standard.transpose();
}

ExemplarEstimate estimate_local(const ExemplarLibrary& library, const Eigen::RowVectorXd& f,
                                Eigen::Index knn, bool local_regression, double ridge,
                                Vector& scratch, std::vector<Eigen::Index>& order) {
  const Matrix& lib = library.descriptions;
  const Eigen::Index S = lib.cols();
  const Eigen::Index D = lib.rows();
  knn = std::min(knn, S);
  const Eigen::VectorXd q =
      ((f - library.centre).array() * library.scale.array()).matrix().transpose();
  scratch = (lib.colwise() - q).colwise().squaredNorm().transpose();
  order.resize(static_cast<std::size_t>(S));
  std::iota(order.begin(), order.end(), Eigen::Index{0});
  const Eigen::Index take = std::min(S, knn + 1);
  std::nth_element(order.begin(), order.begin() + (take - 1), order.end(),
                   [&](Eigen::Index x, Eigen::Index y) { return scratch(x) < scratch(y); });
  const double h2 = scratch(order[static_cast<std::size_t>(take - 1)]);
  Vector w(knn);
  for (Eigen::Index i = 0; i < knn; ++i) {
    const double di = scratch(order[static_cast<std::size_t>(i)]);
    if (local_regression) {
      const double r = h2 > 0.0 ? di / h2 : 0.0;
      w(i) = std::max(0.0, 1.0 - r) * std::max(0.0, 1.0 - r);  // biweight kernel
    } else {
      w(i) = 1.0 / (di + 1e-3);
    }
  }
  if (!(w.sum() > 0.0)) w.setOnes();
  w /= w.sum();
  Matrix Y(knn, 3);
  for (Eigen::Index i = 0; i < knn; ++i)
    Y.row(i) = library.targets.row(order[static_cast<std::size_t>(i)]);
  ExemplarEstimate e;
  if (local_regression) {
    // Weighted ridge regression y ≈ β₀ + βᵀ(f_i − q), intercept free: β₀ is the estimate at q.
    Matrix X(knn, D + 1);
    X.col(0).setOnes();
    for (Eigen::Index i = 0; i < knn; ++i) {
      X.row(i).tail(D) = (lib.col(order[static_cast<std::size_t>(i)]) - q).transpose();
    }
    const Matrix Xw = w.asDiagonal() * X;
    Matrix A = X.transpose() * Xw;
    A.diagonal().tail(D).array() += ridge / static_cast<double>(knn);
    const Matrix B = Xw.transpose() * Y;
    const Matrix beta = A.ldlt().solve(B);
    e.local = beta.row(0).transpose();
    const Matrix residual = Y - X * beta;
    e.variance = (w.asDiagonal() * residual.rowwise().squaredNorm()).sum() / 3.0;
  } else {
    e.local = (w.transpose() * Y).transpose();
    e.variance =
        (w.asDiagonal() * (Y.rowwise() - e.local.transpose()).rowwise().squaredNorm()).sum() / 3.0;
  }
  return e;
}

}  // namespace markerfill::engine::detail
