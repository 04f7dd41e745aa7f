#pragma once

#include <cstddef>
#include <vector>

#include "markerfill/engine/subspace_model.hpp"
#include "markerfill/engine/types.hpp"

namespace markerfill::engine {

struct OutputOptions {
  bool keep_observed = true;               // false: observed samples get the model estimate too
  bool sd_includes_model_residual = true;  // add the training variance the basis misses
};

// The d × 3k matrix U = C_fᵀ over the coordinates of the markers that need an estimate in a
// frame (`need[k] != 0`); used to read the per-coordinate variance diag(C_f P C_fᵀ).
Matrix estimate_directions(const SubspaceModel& model, const std::vector<std::uint8_t>& need);

// Whether marker k of a frame needs an estimate: active and unobserved (every active marker
// when observed samples are replaced by the model estimate, keep_observed false).
inline bool needs_estimate(const SubspaceModel& model, const std::vector<std::uint8_t>& mask,
                           std::size_t k, bool keep_observed) {
  return model.active_markers[k] != 0 && (mask[k] == 0 || !keep_observed);
}

// needs_estimate for every marker of a frame.
std::vector<std::uint8_t> markers_to_estimate(const SubspaceModel& model,
                                              const std::vector<std::uint8_t>& mask,
                                              const OutputOptions& options);

// Writes one output frame. `coordinate_variance` holds diag(C_f P C_fᵀ) for the coordinates
// of the markers in `need`, in marker order (3 per marker). The reported 1σ of a marker is
//   sd = sqrt(mean over its 3 axes of (C P Cᵀ)_ii [+ residual variance_i] + σ_R),
// the per-axis RMS standard deviation of the estimate, in the model's length unit.
void write_estimate(const SubspaceModel& model, const Eigen::Ref<const Vector>& frame,
                    const std::vector<std::uint8_t>& mask, const std::vector<std::uint8_t>& need,
                    const Vector& x, const Vector& coordinate_variance, bool coasted,
                    const OutputOptions& options, Eigen::Ref<Vector> positions, SampleState* states,
                    Eigen::Ref<Vector> sd);

}  // namespace markerfill::engine
