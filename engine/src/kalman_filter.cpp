#include "markerfill/engine/kalman_filter.hpp"

#include <atomic>
#include <cmath>

namespace markerfill::engine {
namespace {

// Relative change of P⁺ between two steps with the same mask below which the recursion is
// taken as converged and the covariances are shared from then on.
constexpr double steady_state_tolerance = 1e-11;

// Process-wide so that ids stay unique across filters (a refit starts a new filter).
std::uint64_t next_matrices_id() {
  static std::atomic<std::uint64_t> counter{1};
  return counter.fetch_add(1, std::memory_order_relaxed);
}

Matrix gather_rows(const Matrix& basis, const std::vector<std::uint8_t>& mask,
                   const std::vector<std::uint8_t>& active, std::uint8_t wanted) {
  Eigen::Index count = 0;
  for (std::size_t k = 0; k < mask.size(); ++k) count += (active[k] != 0 && mask[k] == wanted);
  Matrix rows(3 * count, basis.cols());
  Eigen::Index r = 0;
  for (std::size_t k = 0; k < mask.size(); ++k) {
    if (active[k] != 0 && mask[k] == wanted) {
      rows.middleRows(3 * r, 3) = basis.middleRows(3 * static_cast<Eigen::Index>(k), 3);
      ++r;
    }
  }
  return rows;
}

}  // namespace

std::vector<std::uint8_t> observation_mask(const SubspaceModel& model,
                                           const Eigen::Ref<const Vector>& frame) {
  const Eigen::Index N = model.marker_count();
  std::vector<std::uint8_t> mask(static_cast<std::size_t>(N), 0);
  for (Eigen::Index k = 0; k < N; ++k) {
    mask[static_cast<std::size_t>(k)] =
        model.active_markers[static_cast<std::size_t>(k)] != 0 && std::isfinite(frame(3 * k)) &&
        std::isfinite(frame(3 * k + 1)) && std::isfinite(frame(3 * k + 2));
  }
  return mask;
}

void information_update(const Matrix& P_prior, const Eigen::LLT<Matrix>& prior_llt, const Matrix& S,
                        const Vector& b, const Vector& x_prior, Matrix& P_post, Vector& x_post) {
  (void)P_prior;
  const Eigen::Index d = S.rows();
  const Matrix L = prior_llt.matrixL();
  const Matrix SL = S * L;
  Matrix M = Matrix::Identity(d, d);
  M.noalias() += L.transpose() * SL;
  const Eigen::LLT<Matrix> G(M);
  // Y = G⁻¹ Lᵀ, so that P⁺ = L M⁻¹ Lᵀ = Yᵀ Y.
  const Matrix Y = G.matrixL().solve(L.transpose());
  P_post.noalias() = Y.transpose() * Y;
  const Vector innovation_information = b - S * x_prior;
  x_post = x_prior + P_post * innovation_information;
}

SubspaceKalmanFilter::SubspaceKalmanFilter(std::shared_ptr<const SubspaceModel> model)
    : model_(std::move(model)) {
  const Eigen::Index d = model_->rank();
  gram_ = model_->basis.transpose() * model_->basis;
  x_ = Vector::Zero(d);
  auto initial = std::make_shared<StepMatrices>();
  initial->P_next_prior = model_->component_variance.asDiagonal();
  next_prior_llt_.compute(initial->P_next_prior);
  initial->id = 0;
  initial_prior_ = std::move(initial);
}

Matrix SubspaceKalmanFilter::information_matrix(const std::vector<std::uint8_t>& mask) const {
  const std::vector<std::uint8_t>& active = model_->active_markers;
  Eigen::Index observed = 0;
  Eigen::Index missing = 0;
  for (std::size_t k = 0; k < mask.size(); ++k) {
    if (active[k] == 0) continue;
    observed += mask[k] != 0;
    missing += mask[k] == 0;
  }
  Matrix S;
  if (missing < observed) {
    // C_oᵀC_o = CᵀC − C_mᵀC_m over the missing rows: cheap when few markers are missing.
    const Matrix rows = gather_rows(model_->basis, mask, active, 0);
    S = gram_;
    S.noalias() -= rows.transpose() * rows;
  } else {
    const Matrix rows = gather_rows(model_->basis, mask, active, 1);
    S.noalias() = rows.transpose() * rows;
  }
  S /= model_->sigma_r;
  return S;
}

std::shared_ptr<StepMatrices> SubspaceKalmanFilter::make_matrices(const Matrix& P_prior,
                                                                  const Matrix& S, const Vector& b,
                                                                  const Vector& x_prior,
                                                                  Vector& x_post) {
  auto m = std::make_shared<StepMatrices>();
  information_update(P_prior, next_prior_llt_, S, b, x_prior, m->P_post, x_post);
  m->P_next_prior = m->P_post + model_->Q;
  next_prior_llt_.compute(m->P_next_prior);
  m->J = next_prior_llt_.solve(m->P_post).transpose();
  m->id = next_matrices_id();
  return m;
}

FilterStep SubspaceKalmanFilter::step(const Eigen::Ref<const Vector>& frame) {
  return step(frame, observation_mask(*model_, frame));
}

FilterStep SubspaceKalmanFilter::step(const Eigen::Ref<const Vector>& frame,
                                      const std::vector<std::uint8_t>& mask) {
  const SubspaceModel& model = *model_;
  const StepMatrices& prior = frames_ == 0 ? *initial_prior_ : *last_;
  const Eigen::Index D = model.coordinate_count();
  const Eigen::Index d = model.rank();
  ++frames_;

  bool any_observed = false;
  for (std::uint8_t m : mask) any_observed = any_observed || m != 0;

  FilterStep out;
  if (!any_observed) {
    // Coast: predict only. P⁺ = P⁻ grows by Q each frame, so this never reaches steady state.
    auto m = std::make_shared<StepMatrices>();
    m->P_post = prior.P_next_prior;
    m->P_next_prior = m->P_post + model.Q;
    next_prior_llt_.compute(m->P_next_prior);
    m->J = next_prior_llt_.solve(m->P_post).transpose();
    m->id = next_matrices_id();
    out.x_post = x_;
    out.matrices = m;
    out.coasted = true;
    last_ = std::move(m);
    last_mask_ = mask;
    last_converged_ = false;
    last_S_.resize(0, 0);
    return out;
  }

  const bool same_mask = frames_ > 1 && mask == last_mask_;
  if (!same_mask || last_S_.rows() != d) last_S_ = information_matrix(mask);

  // b = C_oᵀ (y_o − mean_o) / σ_R, with unobserved rows zeroed.
  Vector z = Vector::Zero(D);
  for (std::size_t k = 0; k < mask.size(); ++k) {
    if (mask[k] == 0) continue;
    const Eigen::Index r = 3 * static_cast<Eigen::Index>(k);
    z.segment(r, 3) = frame.segment(r, 3) - model.mean.segment(r, 3);
  }
  Vector b(d);
  b.noalias() = model.basis.transpose() * z;
  b /= model.sigma_r;

  if (same_mask && last_converged_) {
    const Vector innovation_information = b - last_S_ * x_;
    out.x_post = x_ + last_->P_post * innovation_information;
    out.matrices = last_;
    ++reused_;
  } else {
    Vector x_post;
    std::shared_ptr<StepMatrices> m = make_matrices(prior.P_next_prior, last_S_, b, x_, x_post);
    if (same_mask) {
      const double scale = std::max(1e-300, last_->P_post.cwiseAbs().maxCoeff());
      last_converged_ =
          (m->P_post - last_->P_post).cwiseAbs().maxCoeff() <= steady_state_tolerance * scale;
    } else {
      last_converged_ = false;
    }
    out.x_post = std::move(x_post);
    out.matrices = m;
    last_ = std::move(m);
  }
  x_ = out.x_post;
  last_mask_ = mask;
  return out;
}

}  // namespace markerfill::engine
