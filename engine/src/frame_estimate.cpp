#include "markerfill/engine/frame_estimate.hpp"

#include <cmath>

namespace markerfill::engine {

Matrix estimate_directions(const SubspaceModel& model, const std::vector<std::uint8_t>& need) {
  Eigen::Index count = 0;
  for (std::uint8_t n : need) count += n != 0;
  Matrix U(model.rank(), 3 * count);
  Eigen::Index c = 0;
  for (std::size_t k = 0; k < need.size(); ++k) {
    if (need[k] == 0) continue;
    U.middleCols(3 * c, 3) =
        model.basis.middleRows(3 * static_cast<Eigen::Index>(k), 3).transpose();
    ++c;
  }
  return U;
}

std::vector<std::uint8_t> markers_to_estimate(const SubspaceModel& model,
                                              const std::vector<std::uint8_t>& mask,
                                              const OutputOptions& options) {
  std::vector<std::uint8_t> need(mask.size(), 0);
  for (std::size_t k = 0; k < mask.size(); ++k) {
    need[k] = needs_estimate(model, mask, k, options.keep_observed) ? 1 : 0;
  }
  return need;
}

void write_estimate(const SubspaceModel& model, const Eigen::Ref<const Vector>& frame,
                    const std::vector<std::uint8_t>& mask, const std::vector<std::uint8_t>& need,
                    const Vector& x, const Vector& coordinate_variance, bool coasted,
                    const OutputOptions& options, Eigen::Ref<Vector> positions, SampleState* states,
                    Eigen::Ref<Vector> sd) {
  const Eigen::Index N = model.marker_count();
  const double nan = std::nan("");
  Eigen::Index c = 0;
  for (Eigen::Index k = 0; k < N; ++k) {
    const std::size_t ks = static_cast<std::size_t>(k);
    const Eigen::Index r = 3 * k;
    if (model.active_markers[ks] == 0) {
      const bool seen =
          std::isfinite(frame(r)) && std::isfinite(frame(r + 1)) && std::isfinite(frame(r + 2));
      // A marker the model does not know passes through when measured.
      positions.segment(r, 3) = seen ? Vector(frame.segment(r, 3)) : Vector::Constant(3, nan);
      states[ks] = seen ? SampleState::observed : SampleState::unfillable;
      sd(k) = nan;
      continue;
    }
    if (need[ks] != 0) {
      positions.segment(r, 3) = model.mean.segment(r, 3) + model.basis.middleRows(r, 3) * x;
      double v = 0.0;
      for (Eigen::Index a = 0; a < 3; ++a) {
        v += coordinate_variance(3 * c + a);
        if (options.sd_includes_model_residual) v += model.residual_variance(r + a);
      }
      ++c;
      if (mask[ks] != 0) {
        states[ks] = SampleState::observed;
        sd(k) = nan;
      } else {
        states[ks] = coasted ? SampleState::coasted : SampleState::filled;
        sd(k) = std::sqrt(std::max(0.0, v / 3.0) + model.sigma_r);
      }
    } else {
      positions.segment(r, 3) = frame.segment(r, 3);
      states[ks] = SampleState::observed;
      sd(k) = nan;
    }
  }
}

}  // namespace markerfill::engine
