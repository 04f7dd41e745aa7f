#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "markerfill/common/expected.hpp"
#include "markerfill/engine/subspace_model.hpp"
#include "markerfill/engine/types.hpp"

namespace markerfill::app {

// `markerfill fill` refuses inputs whose estimated peak memory exceeds a cap (default 4 GiB,
// --max-memory-gib overrides, 0 = no cap) instead of running out of memory. The estimate is
// the offline fill's peak resident memory, for T frames and D = 3·markers coordinates:
//
//   bytes = 8 · (F·D² + B·T·D) + 12 MiB
//   F = 14, B = 9 when the model is fitted from complete frames,
//   F = 18, B = 18 when it is fitted from pairwise moments (too few complete frames, or
//   --training all; fit_uses_pairwise_moments decides as fit_subspace does).
//
// D² part: the model fits. The tolerance selection fits a model on the training blocks while
// the trial's own model is fitted (two fits at once; the leave-out copy's fit follows the
// trial's on the same thread). One fit holds the TrainingStats moments (two D×D, a D×markers
// and a markers² matrix: 22/9·D²), the covariance and its active copy (2·D²), and in
// build_model the active covariance, the eigensolver's copy and its tridiagonalisation
// (3·D²): 7.4·D², 15·D² for two fits in step; they are less in step the more frames there are
// (12–15·D² measured), hence 14. A pairwise fit also keeps the pair counts, sums and products
// expanded to D×D while it builds the model: 9.4·D² a fit, 19·D² for two in step (18
// measured).
// T·D part: the trial as read, the leave-out copy, the training blocks and the fits'
// complete-frame data, the smoother windows of the trial and of the leave-out copy (positions,
// model estimate, per-frame filter states and estimate directions, which grow with the
// model's rank), the fused result: about 8 frame-sized double buffers measured, plus one of
// headroom for gap predictors of O(frames × markers) memory. A pairwise fit adds its EM
// refinement: the filled and centred training frames of each fit, and the heap its thirty
// iterations' frame-sized temporaries leave behind (freed blocks below M_MMAP_THRESHOLD stay
// resident): 17 buffers measured, 18 with the headroom. 12 MiB: the program, its libraries
// and thread stacks. tests/benchmarks/fill_memory_bench.cpp prints the estimate beside the
// measured peak (docs/fill-memory.md). Known miss: a pairwise fit of a long trial with as many
// frames as coordinates (500 markers x 1000 frames) peaked at about twice the estimate. The
// streaming fill (--lag) is capped by the same estimate (its own peak is not measured).
inline constexpr double default_fill_max_memory_gib = 4.0;
// Above this many markers the O(markers³) model fit takes noticeable time: announced.
inline constexpr std::int64_t slow_fit_markers = 300;

// `pairwise_fit`: the model is fitted from pairwise moments (fit_uses_pairwise_moments); when
// that is unknown, true gives the larger estimate.
[[nodiscard]] double estimate_fill_bytes(std::int64_t frames, std::int64_t markers,
                                         bool pairwise_fit = true);

// Whether fit_subspace fits this trial's model from pairwise moments rather than from its
// complete frames (as it decides: frames complete over the markers seen often enough, at least
// options.min_complete_frames and options.min_complete_fraction of them with automatic
// training).
[[nodiscard]] bool fit_uses_pairwise_moments(const engine::FrameMatrix& frames,
                                             const engine::ModelOptions& options);

// One line explaining the refusal, or std::nullopt when the input fits under the cap.
[[nodiscard]] Expected<void, Error> check_fill_size(std::int64_t frames, std::int64_t markers,
                                                    bool pairwise_fit, double max_memory_gib);

}  // namespace markerfill::app
