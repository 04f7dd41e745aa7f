#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "markerfill/engine/training_stats.hpp"
#include "markerfill/engine/types.hpp"

namespace markerfill::engine {

// Which frames the PCA is learned from.
enum class TrainingFrames : std::uint8_t {
  complete_only,  // published method: frames where every modelled marker is observed
  all_frames,     // partial frames too (pairwise moments, refined by EM when frames are given)
  automatic,      // complete frames when there are enough of them, all frames otherwise
};

// How the process noise Q of the random walk is built (Burke & Lasenby 2016, eq. 3).
enum class ProcessNoise : std::uint8_t {
  diff_std,       // reference code: Q = Cᵀ·diag(std of frame differences)·C
  diff_variance,  // dimensionally consistent: Q = Cᵀ·diag(variance of frame differences)·C
};

struct ModelOptions {
  double tol = 0.0025;               // rank rule: first d singular values hold >= 1 - tol
  std::optional<Eigen::Index> rank;  // fixed rank instead of the rule
  Eigen::Index max_rank = 0;         // 0 = no cap
  double sigma_r = 1e-3;             // measurement noise variance R = σ_R·I (units²)
  double process_noise_scale = 1.0;  // multiplies Q
  ProcessNoise process_noise = ProcessNoise::diff_std;
  TrainingFrames training = TrainingFrames::automatic;
  // automatic: complete frames are used when there are at least this many and at least
  // min_complete_fraction of the training frames. (Measured on the shared trials: the
  // complete-frame PCA beats the partial-frame fit even from a third of the frames.)
  std::int64_t min_complete_frames = 30;
  double min_complete_fraction = 0.0;
  int em_iterations = 30;      // EM refinement passes for all_frames with frames given
  double em_tolerance = 1e-6;  // stop when the relative change of filled values is below
  std::int64_t min_marker_observations = 3;  // a marker seen fewer times is unfillable
};

// The learned subspace: y ≈ mean + basis·x, x ∈ R^d, with a random-walk prior on x.
struct SubspaceModel {
  Vector mean;                // D; zero on inactive coordinates
  Matrix basis;               // D × d; orthonormal columns; zero rows on inactive markers
  Vector component_variance;  // d: training variance along each basis vector
  Matrix Q;                   // d × d process noise per frame
  double sigma_r = 1e-3;      // measurement noise variance (units²)
  Vector residual_variance;   // D: training variance the basis does not explain
  std::vector<std::uint8_t> active_markers;  // N: 1 when the model can estimate the marker
  Vector singular_values;  // all singular values of the (centred) training data, sorted
  std::int64_t training_frames = 0;
  std::string training_source;  // "complete frames", "pairwise moments", "EM"
  std::uint32_t version = 0;

  [[nodiscard]] Eigen::Index rank() const { return basis.cols(); }
  [[nodiscard]] Eigen::Index coordinate_count() const { return basis.rows(); }
  [[nodiscard]] Eigen::Index marker_count() const { return basis.rows() / 3; }
  [[nodiscard]] Eigen::Index active_marker_count() const;
};

// The rank rule of Burke & Lasenby: the smallest d whose first d singular values hold at least
// (1 - tol) of their sum. (The reference Python code takes one component fewer; we follow the
// rule as stated.)
Eigen::Index rank_for_tolerance(const Vector& singular_values_descending, double tol);

// Fits the model from accumulated statistics. Returns std::nullopt when no marker has enough
// observations (or, with complete_only, when there is no complete frame).
std::optional<SubspaceModel> fit_subspace(const TrainingStats& stats, const ModelOptions& options);

// Offline fit from a whole trial: like fit_subspace, and when partial frames are used the
// pairwise estimate is refined by EM (alternating least-squares projection of each frame's
// observed coordinates and re-estimation of mean and basis).
std::optional<SubspaceModel> fit_subspace(const FrameMatrix& frames, const ModelOptions& options);

// Least-squares subspace coordinates of one frame from its observed active coordinates
// (ridge-regularised so that frames with few markers stay well posed).
Vector project_observed(const SubspaceModel& model, const Eigen::Ref<const Vector>& frame);

}  // namespace markerfill::engine
