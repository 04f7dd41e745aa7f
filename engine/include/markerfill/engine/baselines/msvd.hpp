#pragma once

#include <cstddef>
#include <optional>

#include "markerfill/engine/types.hpp"

namespace markerfill::engine::baselines {

// Initial guess for missing samples before the first iteration. Interior gaps are always
// linearly interpolated; this chooses what leading / trailing gaps (one neighbour only) get.
enum class MsvdEdgeInit {
  hold_nearest,  // the first / last observed value, as fill_linear
  column_mean,   // the mean of the column's observed values
};

struct MsvdOptions {
  MsvdEdgeInit edge_init = MsvdEdgeInit::hold_nearest;
  // Rank rule when fixed_rank is empty: the smallest d whose first d singular values hold
  // >= (1 - energy_tolerance) of the sum of all singular values of the centred matrix.
  double energy_tolerance = 0.0025;
  // Keep exactly this many components (clamped to the number of components available).
  std::optional<std::ptrdiff_t> fixed_rank;
  int max_iterations = 100;
  // Stop when ||change of the missing entries|| / ||missing entries - column means|| falls
  // below this (both norms Frobenius over the missing entries only).
  double convergence_tolerance = 1e-6;
};

struct MsvdResult {
  FrameMatrix positions;
  int iterations = 0;            // SVD reconstructions performed
  bool converged = false;        // convergence_tolerance reached within max_iterations
  std::ptrdiff_t rank = 0;       // rank used in the final iteration
  double relative_change = 0.0;  // the convergence measure of the final iteration
};

// Iterative low-rank SVD imputation ("MSVD", the baseline of Li et al. 2009 (DynaMMo) and of
// Burke & Lasenby 2016).
//
// Missing marker samples (any coordinate non-finite; all three coordinates are then estimated)
// are initialised by linear interpolation across interior gaps and per options.edge_init in
// leading / trailing gaps. Then, repeatedly: take the column means, the SVD of
// the centred matrix, the rank-d reconstruction, and overwrite only the missing entries.
// Columns of markers that are never observed are left out of the SVD and stay NaN. Observed
// samples are returned bit for bit.
[[nodiscard]] MsvdResult fill_msvd_detailed(const FrameMatrix& frames,
                                            const MsvdOptions& options = {});

// fill_msvd_detailed(frames, options).positions
[[nodiscard]] FrameMatrix fill_msvd(const FrameMatrix& frames, const MsvdOptions& options = {});

}  // namespace markerfill::engine::baselines
