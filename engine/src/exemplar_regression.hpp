#pragma once

// Private to the engine: the nearest-pose estimate shared by the offline ExemplarPredictor and
// the streaming CausalExemplar.

#include <vector>

#include "markerfill/engine/types.hpp"

namespace markerfill::engine::detail {

// A library of S frames: each one's description (standardised, one column per frame) and the
// gap marker's local position there (one row per frame).
struct ExemplarLibrary {
  Matrix descriptions;        // 3M × S
  Matrix targets;             // S × 3
  Eigen::RowVectorXd centre;  // 3M: mean of the raw descriptions
  Eigen::RowVectorXd scale;   // 3M: 1 / their standard deviation
};

// Standardises `raw` (S × 3M raw descriptions) into `library` (centre, scale, descriptions).
void standardise(const Matrix& raw, ExemplarLibrary& library);

struct ExemplarEstimate {
  Eigen::Vector3d local = Eigen::Vector3d::Zero();
  double variance = 0.0;  // per-axis kernel-weighted spread of the neighbours about the estimate
};

// The marker's local position for the raw description `f` from the knn library frames nearest
// to it: local_regression = a biweight-kernel ridge regression on the centred descriptions whose
// intercept is the estimate (a local-linear kernel estimate, Cleveland & Devlin 1988); else the
// inverse-squared-distance mean. `scratch` holds S distances, `order` S indices (reused).
ExemplarEstimate estimate_local(const ExemplarLibrary& library, const Eigen::RowVectorXd& f,
                                Eigen::Index knn, bool local_regression, double ridge,
                                Vector& scratch, std::vector<Eigen::Index>& order);

}  // namespace markerfill::engine::detail
