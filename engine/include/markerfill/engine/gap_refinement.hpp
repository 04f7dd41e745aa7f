#pragma once

#include <cstdint>

#include "markerfill/engine/subspace_model.hpp"
#include "markerfill/engine/types.hpp"

namespace markerfill::engine {

// Offline refinements on top of the smoothed subspace estimate (our defaults; the published
// method has none of them):
// - boundary correction: the model's error on a marker changes slowly, so its residual
//   (measured − model estimate) at the observed frames next to a gap is carried across the
//   gap by cubic Hermite interpolation (values and least-squares slopes from up to
//   boundary_frames frames on each side; slopes damped for long gaps);
// - spline blending: for short gaps a cubic spline through the marker's own samples is more
//   accurate than any subspace estimate. Each gap is filled with the inverse-variance
//   weighted mean of the two, both error levels estimated on the trial itself (the model's by
//   leave-one-marker-out reconstruction on held-out frames, the spline's by hiding stretches
//   of the same length where the marker is observed).
struct RefineOptions {
  bool boundary_correction = true;
  bool spline_blend = true;
  int boundary_frames = 3;
  double slope_damping_frames = 10.0;  // slope weight = min(1, this / gap length)
  // Longest gap blended with the spline. The spline's error estimate is unreliable for long
  // gaps (blending them made the fill worse), so long gaps keep the subspace estimate.
  Eigen::Index max_spline_gap_frames = 30;
  unsigned seed = 1;  // for the simulated spline gaps (deterministic)
};

// The rank fit_subspace gives for `options` from the singular values of its training data
// (fixed rank or the tolerance rule, max_rank cap, at least 1).
Eigen::Index rank_for_options(const Vector& singular_values, const ModelOptions& options);

// The model restricted to its first `rank` components: what fit_subspace returns on the same
// data with that rank (up to rounding), since the components are the eigenvectors of one
// covariance. The variance of the dropped components goes back to the residual; Q keeps its
// leading block.
SubspaceModel truncate_rank(const SubspaceModel& model, Eigen::Index rank);

// Per-marker RMS 3-D error of reconstructing each marker from all the others with `model`,
// over (at most max_frames of) the frames in which every active marker is observed.
// NaN for inactive markers or when there is no such frame.
Vector leave_one_out_marker_error(const SubspaceModel& model, const FrameMatrix& frames,
                                  const std::vector<Eigen::Index>& frame_rows);

// Model fitted on alternate 1-second-ish blocks of the trial and validated on the others:
// returns per-marker leave-one-out error on the held-out blocks, for the given options.
Vector held_out_marker_error(const FrameMatrix& frames, const ModelOptions& options,
                             Eigen::Index block_frames);

// Chooses the rank tolerance among `candidates` with the lowest mean held-out error (one fit at
// the smallest tolerance, truncated for the others). When `best_error` is given it receives
// held_out_marker_error for the choice (left untouched when no candidate has a finite error).
double select_tolerance(const FrameMatrix& frames, const ModelOptions& options,
                        const std::vector<double>& candidates, Eigen::Index block_frames,
                        Vector* best_error = nullptr);

// Refines the filled samples of `positions` (observed samples untouched). `model_estimate`
// holds the model's estimate for every active marker at every frame (also where observed).
// `model_error` is the per-marker RMS 3-D error level of the model (e.g. held-out).
// When `sd` is given (frames × markers, per-axis 1σ of the filter), the measured error level of
// the estimate actually used is added in quadrature: em²/3 per axis for the subspace estimate,
// em²·es²/(em² + es²)/3 for a spline blend (the inverse-variance combination). The filter's
// covariance alone describes its belief given the model, not the model's own error for a
// missing marker, and covered far fewer than 68 % of true positions within 1σ.
void refine_gaps(const FrameMatrix& frames, const FrameMatrix& model_estimate,
                 const Vector& model_error, const std::vector<SampleState>& states,
                 const RefineOptions& options, FrameMatrix& positions, FrameMatrix* sd = nullptr);

}  // namespace markerfill::engine
