#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "markerfill/engine/types.hpp"

namespace markerfill::engine {

// Fusion of the subspace estimate and the causal relational fill of the missing markers of one
// stream topic (live or smoothed), frame by frame in order.
//
// The subspace's own measured error (held-out frames of its fit) says how well the model
// explains frames like the ones it learned; early in a session, or when the motion changes, it
// was measured far smaller than the real error in gaps (streaming accuracy harness: 1σ
// coverage 1–10 %). Its error is therefore also measured on the stream, from the disagreement
// of the two predictors where both estimate the same missing sample: E|s − r|²/3 = v_s + v_r
// per axis when their errors are independent, and v_r is measured by the relational fill's
// pseudo-gaps, so v_s ≥ mean(|s − r|²/3 − v_r) (method of moments). The excess is averaged
// over the current gap of the marker and, with exponential forgetting, over every gap of the
// topic so far (shrunk towards that pooled value while the gap is young).
//
// A second measure comes from the gaps that closed: the live subspace estimate of the frame
// before a marker reappeared against its observation (per-axis squared error, exponentially
// weighted over the closed gaps). The live topic records it, and the smoothed topic, lag frames
// behind, uses it already for the last frames of the same gap.
struct GapCloseEvidence {
  double closed_gaps = 0.0;
  double subspace_error = 0.0;  // per-axis mm²
};

class StreamFusion {
 public:
  // `records`: this topic (the live one) records the closed gaps into `evidence`; every topic
  // sharing it uses it.
  StreamFusion(Eigen::Index marker_count, bool fuse_relational,
               std::shared_ptr<GapCloseEvidence> evidence, bool records);

  // `positions`, `sd`, `states` hold the subspace estimate (or the frame itself when there is
  // no model); `relational` (D, NaN: none) and its per-axis variances and predictor bits the
  // relational fill of the missing markers. subspace_variance = the model's measured per-axis
  // error (infinity without a model); trust_subspace = false when the residual test failed.
  // Writes the fused positions, sd, states and predictors of the missing markers.
  void fuse(const Vector& frame, const Vector& relational,
            const std::vector<double>& relational_variance,
            const std::vector<std::uint8_t>& relational_predictors, double subspace_variance,
            bool trust_subspace, Vector& positions, Vector& sd, std::vector<SampleState>& states,
            std::vector<std::uint8_t>& predictors);

  // Per-axis error variance (mm²) of the subspace estimate of marker k from the disagreement
  // evidence so far (0 without evidence).
  [[nodiscard]] double disagreement_excess(Eigen::Index k) const;
  // Per-axis error variance (mm²) of the subspace at the gaps closed so far (0: none yet).
  [[nodiscard]] double closed_gap_error() const;

 private:
  void record(Eigen::Index k, double disagreement, double relational_variance);

  Eigen::Index marker_count_;
  bool fuse_relational_;
  GapCloseEvidence* evidence_;  // non-null when this topic records
  std::shared_ptr<GapCloseEvidence> shared_evidence_;
  Vector last_subspace_;  // D: the subspace estimate of each missing marker in the last frame
  std::vector<double> gap_excess_;  // per marker: sum over the current gap of d²/3 − v_r
  std::vector<double> gap_samples_;
  double pooled_excess_ = 0.0;  // exponentially weighted mean of d²/3 − v_r
  double pooled_samples_ = 0.0;
};

}  // namespace markerfill::engine
