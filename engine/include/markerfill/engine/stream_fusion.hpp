#pragma once

#include <array>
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
// can be far smaller than the real error in gaps (docs/streaming.md, "Causal relational and
// exemplar fills"). Its error is therefore also measured on the stream, from the disagreement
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
  // `exemplar` (D, NaN: none; size 0: no exemplar) and `exemplar_spread` (N, per-axis mm²) the
  // causal exemplar's estimate and its neighbours' spread; its error variance is measured like
  // the subspace's, from its disagreement with the relational fill.
  void fuse(const Vector& frame, const Vector& relational,
            const std::vector<double>& relational_variance,
            const std::vector<std::uint8_t>& relational_predictors, const Vector& exemplar,
            const std::vector<double>& exemplar_spread, double subspace_variance,
            bool trust_subspace, Vector& positions, Vector& sd, std::vector<SampleState>& states,
            std::vector<std::uint8_t>& predictors);

  // Per-axis error variance (mm²) of the subspace estimate of marker k from the disagreement
  // evidence so far (0 without evidence).
  [[nodiscard]] double disagreement_excess(Eigen::Index k) const;
  // Per-axis error variance (mm²) of the subspace at the gaps closed so far (0: none yet).
  [[nodiscard]] double closed_gap_error() const;
  // Per-axis error variance (mm²) of the exemplar estimate of marker k whose neighbours' spread
  // is `spread`.
  [[nodiscard]] double exemplar_variance(Eigen::Index k, double spread) const;

 private:
  // Method-of-moments excess d²/3 − v_r of a predictor over the relational fill: per marker over
  // its current gap, and pooled over the topic with exponential forgetting.
  struct Excess {
    explicit Excess(std::size_t markers) : gap_sum(markers, 0.0), gap_samples(markers, 0.0) {}
    void record(std::size_t k, double excess);
    void reset(std::size_t k);
    // Shrunk towards the pooled value while the gap is young; ≥ 0.
    [[nodiscard]] double value(std::size_t k) const;
    std::vector<double> gap_sum;
    std::vector<double> gap_samples;
    double pooled = 0.0;
    double pooled_samples = 0.0;
  };

  Eigen::Index marker_count_;
  bool fuse_relational_;
  GapCloseEvidence* evidence_;  // non-null when this topic records
  std::shared_ptr<GapCloseEvidence> shared_evidence_;
  Vector last_subspace_;  // D: the subspace estimate of each missing marker in the last frame
  Excess subspace_excess_;
  Excess exemplar_excess_;
};

}  // namespace markerfill::engine
