#pragma once

#include <Eigen/Core>

namespace markerfill::engine {

// A rigid motion p' = R·p + t (R a proper rotation, det R = +1).
struct RigidTransform {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();

  [[nodiscard]] Eigen::Vector3d apply(const Eigen::Vector3d& p) const { return R * p + t; }
};

// Weighted least-squares rigid motion taking the points `from` onto `to` (columns are points,
// n ≥ 1, weights ≥ 0, not all zero): minimises Σ w_i |R·from_i + t − to_i|² (Kabsch 1976 /
// Umeyama 1991 without scale, with the reflection fix). With fewer than 3 points, or when the
// weighted point set is (near) collinear so the rotation is not determined, R = I and t is the
// weighted mean displacement (translation-only fallback).
RigidTransform fit_rigid(const Eigen::Ref<const Eigen::Matrix3Xd>& from,
                         const Eigen::Ref<const Eigen::Matrix3Xd>& to,
                         const Eigen::Ref<const Eigen::VectorXd>& weights);

}  // namespace markerfill::engine
