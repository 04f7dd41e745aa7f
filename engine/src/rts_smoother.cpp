#include "markerfill/engine/rts_smoother.hpp"

namespace markerfill::engine {
namespace {

constexpr double converged_tolerance = 1e-12;

Vector project_variance(const Matrix& P, const Matrix& U) {
  const Matrix PU = P * U;
  return (U.array() * PU.array()).colwise().sum().transpose();
}

}  // namespace

SmoothedTrial rts_smooth(const std::vector<FilterStep>& steps,
                         const std::vector<Matrix>& directions) {
  SmoothedTrial out;
  const std::size_t T = steps.size();
  out.x.resize(T);
  out.variance.resize(T);
  if (T == 0) return out;

  // The covariance recursion must run from the end down to the earliest step that wants it.
  std::size_t first_wanted = T;
  for (std::size_t t = 0; t < T && t < directions.size(); ++t) {
    if (directions[t].size() > 0) {
      first_wanted = t;
      break;
    }
  }
  auto wanted = [&](std::size_t t) { return t < directions.size() && directions[t].size() > 0; };

  out.x[T - 1] = steps[T - 1].x_post;
  Matrix P_next = steps[T - 1].matrices->P_post;
  if (wanted(T - 1)) out.variance[T - 1] = project_variance(P_next, directions[T - 1]);
  bool converged = false;
  for (std::size_t t = T - 1; t-- > 0;) {
    const StepMatrices& m = *steps[t].matrices;
    const Vector delta = out.x[t + 1] - steps[t].x_post;
    out.x[t] = steps[t].x_post;
    out.x[t].noalias() += m.J * delta;
    if (t < first_wanted) continue;
    // Same shared matrices as the step after: once P̂ stops changing it stays.
    const bool same = steps[t].matrices == steps[t + 1].matrices;
    if (!(same && converged)) {
      Matrix P = m.P_post;
      const Matrix diff = P_next - m.P_next_prior;
      P.noalias() += m.J * diff * m.J.transpose();
      P = (0.5 * (P + P.transpose())).eval();  // eval: the transpose aliases P
      const double scale = std::max(1e-300, P.cwiseAbs().maxCoeff());
      converged = same && (P - P_next).cwiseAbs().maxCoeff() <= converged_tolerance * scale;
      P_next = std::move(P);
    }
    if (wanted(t)) out.variance[t] = project_variance(P_next, directions[t]);
  }
  return out;
}

}  // namespace markerfill::engine
