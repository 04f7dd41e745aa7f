#include "markerfill/engine/stream_fusion.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace markerfill::engine {
namespace {

constexpr double infinity = std::numeric_limits<double>::infinity();

bool seen(const Vector& frame, Eigen::Index k) {
  return std::isfinite(frame(3 * k)) && std::isfinite(frame(3 * k + 1)) &&
         std::isfinite(frame(3 * k + 2));
}

// Samples of the current gap worth as much as the pooled evidence.
constexpr double pooled_weight = 30.0;
// Forgetting of the pooled evidence per sample (about the last 500 samples).
constexpr double pooled_forgetting = 0.002;

}  // namespace

StreamFusion::StreamFusion(Eigen::Index marker_count, bool fuse_relational,
                           std::shared_ptr<GapCloseEvidence> evidence, bool records)
    : marker_count_(marker_count),
      fuse_relational_(fuse_relational),
      evidence_(records ? evidence.get() : nullptr),
      shared_evidence_(std::move(evidence)),
      last_subspace_(records ? Vector::Constant(3 * marker_count, infinity) : Vector()),
      gap_excess_(static_cast<std::size_t>(marker_count), 0.0),
      gap_samples_(static_cast<std::size_t>(marker_count), 0.0) {}

void StreamFusion::record(Eigen::Index k, double disagreement, double relational_variance) {
  const auto ks = static_cast<std::size_t>(k);
  const double excess = disagreement - relational_variance;
  gap_excess_[ks] += excess;
  gap_samples_[ks] += 1.0;
  pooled_samples_ += 1.0;
  const double alpha = std::max(pooled_forgetting, 1.0 / pooled_samples_);
  pooled_excess_ += alpha * (excess - pooled_excess_);
}

double StreamFusion::closed_gap_error() const {
  return shared_evidence_ && shared_evidence_->closed_gaps > 0.0 ? shared_evidence_->subspace_error
                                                                 : 0.0;
}

double StreamFusion::disagreement_excess(Eigen::Index k) const {
  const auto ks = static_cast<std::size_t>(k);
  const double n = gap_samples_[ks];
  const double n0 = pooled_samples_ > 0.0 ? pooled_weight : 0.0;
  if (n + n0 <= 0.0) return 0.0;
  return std::max(0.0, (gap_excess_[ks] + n0 * pooled_excess_) / (n + n0));
}

void StreamFusion::fuse(const Vector& frame, const Vector& relational,
                        const std::vector<double>& relational_variance,
                        const std::vector<std::uint8_t>& relational_predictors,
                        double subspace_variance, bool trust_subspace, Vector& positions,
                        Vector& sd, std::vector<SampleState>& states,
                        std::vector<std::uint8_t>& predictors) {
  const Eigen::Index N = marker_count_;
  predictors.assign(static_cast<std::size_t>(N), predictor_none);
  for (Eigen::Index k = 0; k < N; ++k) {
    const auto ks = static_cast<std::size_t>(k);
    const SampleState state = states[ks];
    const bool subspace = state == SampleState::filled || state == SampleState::coasted;
    if (seen(frame, k)) {
      if (subspace) predictors[ks] = predictor_subspace;  // model estimate of an observed one
      gap_excess_[ks] = 0.0;
      gap_samples_[ks] = 0.0;
      if (evidence_ != nullptr && std::isfinite(last_subspace_(3 * k))) {
        // The gap closed: the subspace estimate of the frame before against this observation.
        const double e2 =
            (last_subspace_.segment<3>(3 * k) - frame.segment<3>(3 * k)).squaredNorm() / 3.0;
        evidence_->closed_gaps += 1.0;
        const double alpha = std::max(0.2, 1.0 / evidence_->closed_gaps);
        evidence_->subspace_error += alpha * (e2 - evidence_->subspace_error);
      }
      if (evidence_ != nullptr) last_subspace_.segment<3>(3 * k).setConstant(infinity);
      continue;
    }
    if (evidence_ != nullptr) {
      last_subspace_.segment<3>(3 * k) = subspace && trust_subspace
                                             ? Eigen::Vector3d(positions.segment<3>(3 * k))
                                             : Eigen::Vector3d::Constant(infinity);
    }
    const bool has_relational = std::isfinite(relational(3 * k));
    if (subspace && (!has_relational || (!fuse_relational_ && trust_subspace))) {
      predictors[ks] = predictor_subspace;
      if (fuse_relational_) {
        const double v = std::max(
            {subspace_variance, sd(k) * sd(k), disagreement_excess(k), closed_gap_error()});
        sd(k) = std::sqrt(v);
      }
      continue;
    }
    if (!has_relational) continue;
    const Eigen::Vector3d r = relational.segment<3>(3 * k);
    const double vr = relational_variance[ks];
    double vs = infinity;
    if (subspace && trust_subspace) {
      const Eigen::Vector3d s = positions.segment<3>(3 * k);
      record(k, (s - r).squaredNorm() / 3.0, vr);
      vs = std::max({subspace_variance, sd(k) * sd(k), disagreement_excess(k), closed_gap_error()});
    }
    // The winner alone when it is clearly better (100× smaller variance), else
    // inverse-variance weights.
    if (vs * 100.0 < vr) {
      sd(k) = std::sqrt(vs);
      predictors[ks] = predictor_subspace;
    } else if (vr * 100.0 < vs) {
      positions.segment<3>(3 * k) = r;
      sd(k) = std::sqrt(vr);
      predictors[ks] = relational_predictors[ks];
    } else {
      const double ws = 1.0 / vs;
      const double wr = 1.0 / vr;
      const Eigen::Vector3d s = positions.segment<3>(3 * k);
      positions.segment<3>(3 * k) = (ws * s + wr * r) / (ws + wr);
      // The two errors are correlated (both follow the same neighbours' motion), so the
      // fused variance claims no gain over the better one.
      sd(k) = std::sqrt(std::min(vs, vr));
      predictors[ks] = predictor_subspace | relational_predictors[ks];
    }
    states[ks] = SampleState::filled;
  }
}

}  // namespace markerfill::engine
