#pragma once

#include <Eigen/Cholesky>
#include <cstdint>
#include <memory>
#include <vector>

#include "markerfill/engine/subspace_model.hpp"
#include "markerfill/engine/types.hpp"

namespace markerfill::engine {

// Covariances of one filter step. Immutable once built; consecutive frames with the same set of
// observed markers share one instance once the Riccati recursion has converged (the steady
// state), which is what makes the per-frame cost O(m·d + d²) in long stretches. Only what the
// smoothers read is kept (P⁻_t is the previous step's P_next_prior; the filter holds the
// Cholesky factor it needs next): an offline smoothing pass holds one per changing step.
struct StepMatrices {
  Matrix P_post;         // P⁺_t
  Matrix P_next_prior;   // P⁻_{t+1} = P⁺_t + Q (random walk)
  Matrix J;              // RTS gain J_t = P⁺_t (P⁻_{t+1})⁻¹
  std::uint64_t id = 0;  // unique per instance: equal ids mean identical matrices
};

struct FilterStep {
  Vector x_post;  // x⁺_t
  std::shared_ptr<const StepMatrices> matrices;
  bool coasted = false;  // no active marker observed: predict only
};

// Per-marker observation mask: 1 = all three coordinates finite and the marker is modelled.
std::vector<std::uint8_t> observation_mask(const SubspaceModel& model,
                                           const Eigen::Ref<const Vector>& frame);

// One information-form measurement update (Burke & Lasenby 2016, eqs. 4-8, rewritten in
// information form): with S = HᵀR⁻¹H and b = HᵀR⁻¹z,
//   P⁺ = (P⁻⁻¹ + S)⁻¹,  x⁺ = x⁻ + P⁺ (b − S x⁻).
// Evaluated as P⁺ = L (I + LᵀSL)⁻¹ Lᵀ with P⁻ = LLᵀ: the matrix inverted has eigenvalues >= 1,
// and P⁺ comes out as a product W·Wᵀ, so it stays symmetric positive semi-definite.
// Cost O(d³); no m×m matrix is ever formed.
void information_update(const Matrix& P_prior, const Eigen::LLT<Matrix>& prior_llt, const Matrix& S,
                        const Vector& b, const Vector& x_prior, Matrix& P_post, Vector& x_post);

// Random-walk Kalman filter in the subspace of a SubspaceModel (eqs. 2-3 of the paper):
// x_t = x_{t-1} + w_t, w ~ N(0, Q); y_t = mean + C x_t + v_t, v ~ N(0, σ_R I), with the
// measurement rows restricted to the observed coordinates of the frame.
class SubspaceKalmanFilter {
 public:
  explicit SubspaceKalmanFilter(std::shared_ptr<const SubspaceModel> model);

  // Filters one frame (D values, NaN = missing) and returns its step. The mask is computed
  // from the frame unless given.
  FilterStep step(const Eigen::Ref<const Vector>& frame);
  FilterStep step(const Eigen::Ref<const Vector>& frame, const std::vector<std::uint8_t>& mask);

  [[nodiscard]] const SubspaceModel& model() const { return *model_; }
  [[nodiscard]] const std::shared_ptr<const SubspaceModel>& model_ptr() const { return model_; }
  [[nodiscard]] std::int64_t frames_filtered() const { return frames_; }
  // How many steps reused the previous step's covariances (steady state).
  [[nodiscard]] std::int64_t steady_state_steps() const { return reused_; }

  // Information matrix S = C_oᵀ C_o / σ_R for a mask; O(k·d²) for k = the cheaper of
  // observed and missing active markers.
  [[nodiscard]] Matrix information_matrix(const std::vector<std::uint8_t>& mask) const;

 private:
  // A new step's matrices from the prior P⁻, whose factor next_prior_llt_ holds on entry; on
  // return it holds the factor of the step's P_next_prior.
  std::shared_ptr<StepMatrices> make_matrices(const Matrix& P_prior, const Matrix& S,
                                              const Vector& b, const Vector& x_prior,
                                              Vector& x_post);

  std::shared_ptr<const SubspaceModel> model_;
  Matrix gram_;  // Cᵀ C over active rows (I up to rounding)
  Vector x_;     // x⁺ of the last step (x⁻ of the next)
  std::shared_ptr<const StepMatrices> last_;
  std::shared_ptr<StepMatrices> initial_prior_;  // P⁻_0 = diag(component variance)
  // Cholesky factor of the next step's prior: of initial_prior_ before the first step, then of
  // last_->P_next_prior (always computed: a default LLT holds an indeterminate status).
  Eigen::LLT<Matrix> next_prior_llt_;
  std::vector<std::uint8_t> last_mask_;
  Matrix last_S_;
  bool last_converged_ = false;
  std::int64_t frames_ = 0;
  std::int64_t reused_ = 0;
};

}  // namespace markerfill::engine
