#include "markerfill/engine/rigid_transform.hpp"

#include <Eigen/LU>
#include <Eigen/SVD>

namespace markerfill::engine {

RigidTransform fit_rigid(const Eigen::Ref<const Eigen::Matrix3Xd>& from,
                         const Eigen::Ref<const Eigen::Matrix3Xd>& to,
                         const Eigen::Ref<const Eigen::VectorXd>& weights) {
  RigidTransform out;
  const double total = weights.sum();
  if (from.cols() == 0 || !(total > 0.0)) return out;
  const Eigen::Vector3d from_mean = from * weights / total;
  const Eigen::Vector3d to_mean = to * weights / total;
  out.t = to_mean - from_mean;
  if (from.cols() < 3) return out;

  const Eigen::Matrix3Xd a = from.colwise() - from_mean;
  const Eigen::Matrix3Xd b = to.colwise() - to_mean;
  // Cross-covariance H = Σ w_i a_i b_iᵀ; R = V·diag(1, 1, sign det(V·Uᵀ))·Uᵀ from H = U·S·Vᵀ.
  const Eigen::Matrix3d H = a * weights.asDiagonal() * b.transpose();
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d s = svd.singularValues();
  // The second singular value measures the spread of the points off a line: when it is tiny
  // relative to the first, the rotation about that line is not determined.
  if (!(s(0) > 0.0) || s(1) < 1e-9 * s(0)) return out;
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  const Eigen::Matrix3d V = svd.matrixV();
  const Eigen::Matrix3d U = svd.matrixU();
  if ((V * U.transpose()).determinant() < 0.0) D(2, 2) = -1.0;
  out.R = V * D * U.transpose();
  out.t = to_mean - out.R * from_mean;
  return out;
}

}  // namespace markerfill::engine
