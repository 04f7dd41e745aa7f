#include "markerfill/engine/stream_fusion.hpp"

#include <algorithm>
#include <array>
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
      subspace_excess_(static_cast<std::size_t>(marker_count)),
      exemplar_excess_(static_cast<std::size_t>(marker_count)) {}

void StreamFusion::Excess::record(std::size_t k, double excess) {
  gap_sum[k] += excess;
  gap_samples[k] += 1.0;
  pooled_samples += 1.0;
  const double alpha = std::max(pooled_forgetting, 1.0 / pooled_samples);
  pooled += alpha * (excess - pooled);
}

void StreamFusion::Excess::reset(std::size_t k) {
  gap_sum[k] = 0.0;
  gap_samples[k] = 0.0;
}

double StreamFusion::Excess::value(std::size_t k) const {
  const double n = gap_samples[k];
  const double n0 = pooled_samples > 0.0 ? pooled_weight : 0.0;
  if (n + n0 <= 0.0) return 0.0;
  return std::max(0.0, (gap_sum[k] + n0 * pooled) / (n + n0));
}

double StreamFusion::closed_gap_error() const {
  return shared_evidence_ && shared_evidence_->closed_gaps > 0.0 ? shared_evidence_->subspace_error
                                                                 : 0.0;
}

double StreamFusion::disagreement_excess(Eigen::Index k) const {
  return subspace_excess_.value(static_cast<std::size_t>(k));
}

double StreamFusion::exemplar_variance(Eigen::Index k, double spread) const {
  // Without any evidence yet, the neighbours' spread understates the error of a pose far from
  // the library's (as offline, where it is calibrated on pseudo gaps): 4σ.
  return std::max(16.0 * spread, exemplar_excess_.value(static_cast<std::size_t>(k)));
}

void StreamFusion::fuse(const Vector& frame, const Vector& relational,
                        const std::vector<double>& relational_variance,
                        const std::vector<std::uint8_t>& relational_predictors,
                        const Vector& exemplar, const std::vector<double>& exemplar_spread,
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
      subspace_excess_.reset(ks);
      exemplar_excess_.reset(ks);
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
    const bool has_exemplar =
        fuse_relational_ && exemplar.size() > 0 && std::isfinite(exemplar(3 * k));
    if (subspace && ((!has_relational && !has_exemplar) || (!fuse_relational_ && trust_subspace))) {
      predictors[ks] = predictor_subspace;
      if (fuse_relational_) {
        const double v = std::max(
            {subspace_variance, sd(k) * sd(k), disagreement_excess(k), closed_gap_error()});
        sd(k) = std::sqrt(v);
      }
      continue;
    }
    if (!has_relational && !has_exemplar) continue;
    // Candidates: subspace, relational, exemplar, each with its measured per-axis variance.
    std::array<Eigen::Vector3d, 3> estimate;
    std::array<double, 3> variance{infinity, infinity, infinity};
    std::array<double, 3> reported = variance;  // the sd reported: measured variances
    std::array<std::uint8_t, 3> bits{predictor_subspace, relational_predictors[ks],
                                     predictor_exemplar};
    const Eigen::Vector3d r =
        has_relational ? Eigen::Vector3d(relational.segment<3>(3 * k)) : Eigen::Vector3d::Zero();
    estimate[1] = r;
    if (has_relational) variance[1] = reported[1] = relational_variance[ks];
    if (subspace && trust_subspace) {
      estimate[0] = positions.segment<3>(3 * k);
      if (has_relational)
        subspace_excess_.record(ks, (estimate[0] - r).squaredNorm() / 3.0 - variance[1]);
      variance[0] = reported[0] =
          std::max({subspace_variance, sd(k) * sd(k), disagreement_excess(k), closed_gap_error()});
    }
    if (has_exemplar) {
      estimate[2] = exemplar.segment<3>(3 * k);
      if (has_relational)
        exemplar_excess_.record(ks, (estimate[2] - r).squaredNorm() / 3.0 - variance[1]);
      // Weighted by 4 × its neighbours' spread: its disagreement with the relational fill
      // (whose own variance is calibrated on pseudo gaps of observed markers) attributes to it
      // errors that are the relational fill's, and weighting by it lost on long trials
      // (docs/streaming.md, "Choices measured and rejected"); the reported sd is the measured one.
      variance[2] = 4.0 * exemplar_spread[ks];
      reported[2] = exemplar_variance(k, exemplar_spread[ks]);
      // Its spread does not grow with the gap's age as its error does: no narrower than the
      // relational fill's, which is measured by age.
      if (has_relational) reported[2] = std::max(reported[2], variance[1]);
    }
    // Inverse-variance weights over the candidates within 100× of the best one (a clearly
    // better one alone). The errors are correlated (all follow the same neighbours' motion), so
    // the fused variance claims no gain: it is the measured variance of the candidate weighted
    // most.
    const double best = std::min({variance[0], variance[1], variance[2]});
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    double weight = 0.0;
    std::uint8_t used = predictor_none;
    int kept = 0;
    std::size_t only = 0;
    for (std::size_t c = 0; c < 3; ++c) {
      if (!std::isfinite(variance[c]) || variance[c] > 100.0 * best) continue;
      const double w = 1.0 / variance[c];
      sum += w * estimate[c];
      weight += w;
      used |= bits[c];
      if (kept == 0 || variance[c] < variance[only]) only = c;
      ++kept;
    }
    positions.segment<3>(3 * k) = kept == 1 ? estimate[only] : Eigen::Vector3d(sum / weight);
    sd(k) = std::sqrt(reported[only]);
    predictors[ks] = used;
    states[ks] = SampleState::filled;
  }
}

}  // namespace markerfill::engine
