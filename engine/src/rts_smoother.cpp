#include "markerfill/engine/rts_smoother.hpp"

namespace markerfill::engine {

SmoothedTrial rts_smooth(const std::vector<FilterStep>& steps,
                         const std::vector<std::uint8_t>& want_covariance) {
  SmoothedTrial out;
  const std::size_t T = steps.size();
  out.x.resize(T);
  out.P.resize(T);
  if (T == 0) return out;

  // The covariance recursion must run from the end down to the earliest step that wants it.
  std::size_t first_wanted = T;
  for (std::size_t t = 0; t < T; ++t) {
    if (t < want_covariance.size() && want_covariance[t] != 0) {
      first_wanted = t;
      break;
    }
  }

  out.x[T - 1] = steps[T - 1].x_post;
  Matrix P_next = steps[T - 1].matrices->P_post;
  if (first_wanted <= T - 1 && want_covariance[T - 1] != 0) out.P[T - 1] = P_next;
  for (std::size_t t = T - 1; t-- > 0;) {
    const StepMatrices& m = *steps[t].matrices;
    const Vector delta = out.x[t + 1] - steps[t].x_post;
    out.x[t] = steps[t].x_post + m.J * delta;
    if (t >= first_wanted) {
      Matrix P = m.P_post;
      const Matrix diff = P_next - m.P_next_prior;
      P.noalias() += m.J * diff * m.J.transpose();
      P_next = 0.5 * (P + P.transpose());
      if (want_covariance[t] != 0) out.P[t] = P_next;
    }
  }
  return out;
}

}  // namespace markerfill::engine
