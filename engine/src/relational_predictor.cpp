#include "markerfill/engine/relational_predictor.hpp"

#include <algorithm>
#include <cmath>

#include "markerfill/engine/rigid_transform.hpp"

namespace markerfill::engine {
namespace {

struct Neighbour {
  Eigen::Index marker = 0;
  double distance_variance = 0.0;  // units²
};

Eigen::Vector3d position(const FrameMatrix& frames, Eigen::Index t, Eigen::Index k) {
  return frames.row(t).segment<3>(3 * k).transpose();
}

}  // namespace

RelationalPredictor::RelationalPredictor(const FrameMatrix& frames, RelationalOptions options)
    : frames_(frames), options_(options) {}

bool RelationalPredictor::one_side(const Gap& gap, Eigen::Index reference, int step,
                                   GapPositions& positions, Vector& variance,
                                   std::vector<std::uint8_t>& valid) const {
  const Eigen::Index T = frames_.rows();
  const Eigen::Index N = frames_.cols() / 3;
  const Eigen::Index k = gap.marker;
  const Eigen::Index L = gap.length_frames;
  positions.setZero(L, 3);
  variance.setConstant(L, std::nan(""));
  valid.assign(static_cast<std::size_t>(L), 0);
  if (reference < 0 || reference >= T || !marker_observed(frames_, reference, k)) return false;
  const Eigen::Index window =
      std::min(options_.max_window_frames, std::max(options_.min_window_frames, L));

  std::vector<Neighbour> candidates;
  for (Eigen::Index j = 0; j < N; ++j) {
    if (j == k || !marker_observed(frames_, reference, j)) continue;
    Eigen::Index in_gap = 0;
    for (Eigen::Index u = gap.start_frame; u < gap.end_frame(); ++u) {
      in_gap += marker_observed(frames_, u, j);
    }
    if (2 * in_gap < L) continue;
    // Welford mean / variance of |p_k − p_j| over the window.
    double mean = 0.0;
    double m2 = 0.0;
    Eigen::Index n = 0;
    Eigen::Index u = reference;
    for (Eigen::Index i = 0; i < window && u >= 0 && u < T; ++i, u += step) {
      if (!marker_observed(frames_, u, k) || !marker_observed(frames_, u, j)) continue;
      const double d = (position(frames_, u, k) - position(frames_, u, j)).norm();
      ++n;
      const double delta = d - mean;
      mean += delta / static_cast<double>(n);
      m2 += delta * (d - mean);
    }
    if (n < 3 || 2 * n < std::min<Eigen::Index>(window, std::abs(u - reference))) continue;
    candidates.push_back(Neighbour{j, m2 / static_cast<double>(n - 1)});
  }
  if (candidates.empty()) return false;
  // A neighbour that drops out mid-gap makes the fitted motion jump: when enough neighbours are
  // observed over the whole gap, only they are used.
  std::vector<Neighbour> complete;
  for (const Neighbour& c : candidates) {
    bool all = true;
    for (Eigen::Index u = gap.start_frame; u < gap.end_frame() && all; ++u) {
      all = marker_observed(frames_, u, c.marker);
    }
    if (all) complete.push_back(c);
  }
  if (static_cast<int>(complete.size()) >= std::min(3, static_cast<int>(candidates.size()))) {
    candidates = std::move(complete);
  }
  const std::size_t keep =
      std::min(candidates.size(), static_cast<std::size_t>(std::max(1, options_.max_neighbours)));
  std::partial_sort(candidates.begin(), candidates.begin() + static_cast<std::ptrdiff_t>(keep),
                    candidates.end(), [](const Neighbour& a, const Neighbour& b) {
                      return a.distance_variance < b.distance_variance;
                    });
  candidates.resize(keep);

  const Eigen::Vector3d target = position(frames_, reference, k);
  Eigen::Matrix3Xd from(3, static_cast<Eigen::Index>(keep));
  Eigen::Matrix3Xd to(3, static_cast<Eigen::Index>(keep));
  Eigen::VectorXd weights(static_cast<Eigen::Index>(keep));
  bool any = false;
  for (Eigen::Index i = 0; i < L; ++i) {
    const Eigen::Index u = gap.start_frame + i;
    Eigen::Index n = 0;
    double weighted_variance = 0.0;
    for (const Neighbour& c : candidates) {
      if (!marker_observed(frames_, u, c.marker)) continue;
      from.col(n) = position(frames_, reference, c.marker);
      to.col(n) = position(frames_, u, c.marker);
      weights(n) = options_.weighted ? 1.0 / (c.distance_variance + options_.variance_floor) : 1.0;
      weighted_variance += weights(n) * c.distance_variance;
      ++n;
    }
    if (n == 0) continue;
    const RigidTransform motion = fit_rigid(from.leftCols(n), to.leftCols(n), weights.head(n));
    positions.row(i) = motion.apply(target).transpose();
    variance(i) = weighted_variance / weights.head(n).sum() / 3.0;
    valid[static_cast<std::size_t>(i)] = 1;
    any = true;
  }
  return any;
}

std::optional<GapPrediction> RelationalPredictor::predict(const Gap& gap) const {
  const Eigen::Index L = gap.length_frames;
  if (L <= 0 || gap.start_frame < 0 || gap.end_frame() > frames_.rows()) return std::nullopt;
  const bool use_forward = options_.direction != RelationalDirection::backward;
  const bool use_backward = options_.direction != RelationalDirection::forward;
  GapPositions forward;
  GapPositions backward;
  Vector forward_variance;
  Vector backward_variance;
  std::vector<std::uint8_t> forward_valid;
  std::vector<std::uint8_t> backward_valid;
  const bool has_forward = use_forward && one_side(gap, gap.start_frame - 1, -1, forward,
                                                   forward_variance, forward_valid);
  const bool has_backward = use_backward && one_side(gap, gap.end_frame(), +1, backward,
                                                     backward_variance, backward_valid);
  if (!has_forward && !has_backward) return std::nullopt;
  GapPrediction out;
  out.positions.resize(L, 3);
  out.variance.resize(L);
  for (Eigen::Index i = 0; i < L; ++i) {
    const bool f = has_forward && forward_valid[static_cast<std::size_t>(i)] != 0;
    const bool b = has_backward && backward_valid[static_cast<std::size_t>(i)] != 0;
    if (!f && !b) return std::nullopt;
    if (f && b) {
      // Linear cross-fade: each side's weight falls to zero at the far boundary.
      const double a = static_cast<double>(i + 1) / static_cast<double>(L + 1);
      out.positions.row(i) = (1.0 - a) * forward.row(i) + a * backward.row(i);
      out.variance(i) = (1.0 - a) * (1.0 - a) * forward_variance(i) + a * a * backward_variance(i);
    } else if (f) {
      out.positions.row(i) = forward.row(i);
      out.variance(i) = forward_variance(i);
    } else {
      out.positions.row(i) = backward.row(i);
      out.variance(i) = backward_variance(i);
    }
  }
  return out;
}

}  // namespace markerfill::engine
