#include "markerfill/engine/exemplar_predictor.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "exemplar_regression.hpp"

namespace markerfill::engine {
namespace {

Eigen::Vector3d position(const FrameMatrix& frames, Eigen::Index t, Eigen::Index k) {
  return frames.row(t).segment<3>(3 * k).transpose();
}

RigidTransform fit_shape(const Eigen::Matrix3Xd& shape, const FrameMatrix& frames, Eigen::Index t,
                         const std::vector<Eigen::Index>& markers) {
  Eigen::Matrix3Xd to(3, shape.cols());
  for (Eigen::Index i = 0; i < shape.cols(); ++i) {
    to.col(i) = position(frames, t, markers[static_cast<std::size_t>(i)]);
  }
  return fit_rigid(shape, to, Eigen::VectorXd::Ones(shape.cols()));
}

bool all_observed(const FrameMatrix& frames, Eigen::Index t,
                  const std::vector<Eigen::Index>& markers) {
  return std::all_of(markers.begin(), markers.end(),
                     [&](Eigen::Index k) { return marker_observed(frames, t, k); });
}

// Local coordinates Rᵀ(x − t) of `markers` at frame t, written into `out` (3 per marker).
void describe(const FrameMatrix& frames, Eigen::Index t, const RigidTransform& motion,
              const std::vector<Eigen::Index>& markers, Eigen::Ref<Eigen::RowVectorXd> out) {
  for (std::size_t i = 0; i < markers.size(); ++i) {
    const Eigen::Vector3d local =
        motion.R.transpose() * (position(frames, t, markers[i]) - motion.t);
    out.segment<3>(3 * static_cast<Eigen::Index>(i)) = local.transpose();
  }
}

}  // namespace

ExemplarPredictor::ExemplarPredictor(const FrameMatrix& frames, ExemplarOptions options)
    : frames_(frames), options_(options) {
  const Eigen::Index cap = std::max<Eigen::Index>(1, options_.max_library_frames);
  stride_ = std::max<Eigen::Index>(1, (frames_.rows() + cap - 1) / cap);
}

const std::vector<double>& ExemplarPredictor::distance_spread(Eigen::Index marker) const {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    const auto found = spread_.find(marker);
    if (found != spread_.end()) return found->second;
  }
  const Eigen::Index T = frames_.rows();
  const Eigen::Index N = frames_.cols() / 3;
  Vector n = Vector::Zero(N);
  Vector mean = Vector::Zero(N);
  Vector m2 = Vector::Zero(N);
  for (Eigen::Index t = 0; t < T; t += stride_) {
    if (!marker_observed(frames_, t, marker)) continue;
    const Eigen::Vector3d p = position(frames_, t, marker);
    for (Eigen::Index k = 0; k < N; ++k) {
      if (k == marker || !marker_observed(frames_, t, k)) continue;
      // Welford's running mean and variance of the distance.
      const double d = (p - position(frames_, t, k)).norm();
      n(k) += 1.0;
      const double delta = d - mean(k);
      mean(k) += delta / n(k);
      m2(k) += delta * (d - mean(k));
    }
  }
  const double min_common =
      static_cast<double>(std::min(options_.min_common_frames, std::max<Eigen::Index>(3, T / 4)));
  std::vector<double> spread(static_cast<std::size_t>(N), std::nan(""));
  for (Eigen::Index k = 0; k < N; ++k) {
    if (n(k) >= min_common && n(k) >= 3.0) {
      spread[static_cast<std::size_t>(k)] = std::sqrt(m2(k) / (n(k) - 1.0));
    }
  }
  const std::lock_guard<std::mutex> lock(mutex_);
  return spread_.emplace(marker, std::move(spread)).first->second;
}

std::shared_ptr<const ExemplarPredictor::LocalFrames> ExemplarPredictor::local_frames(
    const std::vector<Eigen::Index>& frame_set) const {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    const auto found = local_.find(frame_set);
    if (found != local_.end()) return found->second;
  }
  const Eigen::Index T = frames_.rows();
  const Eigen::Index grid = (T + stride_ - 1) / stride_;
  auto out = std::make_shared<LocalFrames>();
  out->motion.resize(static_cast<std::size_t>(grid));
  out->valid.assign(static_cast<std::size_t>(grid), 0);
  const Eigen::Index K = static_cast<Eigen::Index>(frame_set.size());
  bool have_shape = false;
  for (Eigen::Index g = 0; g < grid; ++g) {
    const Eigen::Index t = g * stride_;
    if (!all_observed(frames_, t, frame_set)) continue;
    if (!have_shape) {
      out->shape.resize(3, K);
      for (Eigen::Index i = 0; i < K; ++i) {
        out->shape.col(i) = position(frames_, t, frame_set[static_cast<std::size_t>(i)]);
      }
      have_shape = true;
    }
    out->motion[static_cast<std::size_t>(g)] = fit_shape(out->shape, frames_, t, frame_set);
    out->valid[static_cast<std::size_t>(g)] = 1;
  }
  std::shared_ptr<const LocalFrames> result = have_shape ? std::move(out) : nullptr;
  const std::lock_guard<std::mutex> lock(mutex_);
  return local_.emplace(frame_set, std::move(result)).first->second;
}

std::optional<GapPrediction> ExemplarPredictor::predict(const Gap& gap) const {
  const Eigen::Index T = frames_.rows();
  const Eigen::Index N = frames_.cols() / 3;
  const Eigen::Index j = gap.marker;
  const Eigen::Index a = gap.start_frame;
  const Eigen::Index b = gap.end_frame();
  const Eigen::Index L = gap.length_frames;
  if (L <= 0 || a < 0 || b > T || j < 0 || j >= N) return std::nullopt;

  // 1. Neighbours observed through the whole gap, most rigid first.
  const std::vector<double>& spread = distance_spread(j);
  std::vector<Eigen::Index> ranked;
  for (Eigen::Index k = 0; k < N; ++k) {
    if (k == j || !std::isfinite(spread[static_cast<std::size_t>(k)])) continue;
    bool through = true;
    for (Eigen::Index u = a; u < b && through; ++u) through = marker_observed(frames_, u, k);
    if (through) ranked.push_back(k);
  }
  if (ranked.size() < 3) return std::nullopt;
  std::stable_sort(ranked.begin(), ranked.end(), [&](Eigen::Index x, Eigen::Index y) {
    return spread[static_cast<std::size_t>(x)] < spread[static_cast<std::size_t>(y)];
  });
  const std::size_t K = std::min(ranked.size(), static_cast<std::size_t>(options_.frame_markers));
  const std::size_t M = std::min(
      ranked.size(),
      static_cast<std::size_t>(std::max(options_.describing_markers, options_.frame_markers)));
  std::vector<Eigen::Index> frame_set(ranked.begin(), ranked.begin() + static_cast<long>(K));
  std::sort(frame_set.begin(), frame_set.end());
  const std::vector<Eigen::Index> describing(ranked.begin(), ranked.begin() + static_cast<long>(M));
  const std::shared_ptr<const LocalFrames> local = local_frames(frame_set);
  if (!local) return std::nullopt;

  // 2. The library: grid frames away from the gap where the frame set, j and the describing
  // markers are observed; descriptions and j's local positions.
  std::vector<Eigen::Index> library;
  for (std::size_t g = 0; g < local->valid.size(); ++g) {
    const Eigen::Index t = static_cast<Eigen::Index>(g) * stride_;
    if (local->valid[g] == 0) continue;
    if (t >= a - options_.exclusion_frames && t < b + options_.exclusion_frames) continue;
    if (!marker_observed(frames_, t, j) || !all_observed(frames_, t, describing)) continue;
    library.push_back(static_cast<Eigen::Index>(g));
  }
  // A short trial's library is small: then k shrinks with it (half the library), down to
  // min_nearest_frames.
  const Eigen::Index S = static_cast<Eigen::Index>(library.size());
  const Eigen::Index knn = std::min<Eigen::Index>(std::max(1, options_.nearest_frames), S / 2);
  if (knn < std::max(1, options_.min_nearest_frames)) return std::nullopt;
  const Eigen::Index D = 3 * static_cast<Eigen::Index>(M);
  Matrix description(S, D);  // row-major access below is by row: the scan is over rows
  Matrix target(S, 3);
  const std::vector<Eigen::Index> only_j{j};
  for (Eigen::Index s = 0; s < S; ++s) {
    const Eigen::Index g = library[static_cast<std::size_t>(s)];
    const RigidTransform& motion = local->motion[static_cast<std::size_t>(g)];
    Eigen::RowVectorXd row(D);
    describe(frames_, g * stride_, motion, describing, row);
    description.row(s) = row;
    Eigen::RowVectorXd y(3);
    describe(frames_, g * stride_, motion, only_j, y);
    target.row(s) = y;
  }
  detail::ExemplarLibrary library_set;
  detail::standardise(description, library_set);
  library_set.targets = std::move(target);

  // 3. The estimate of j's local position (and its spread) at frame u.
  using Estimate = detail::ExemplarEstimate;
  Vector d2(S);
  std::vector<Eigen::Index> order;
  const auto estimate_at = [&](Eigen::Index u, const RigidTransform& motion) {
    Eigen::RowVectorXd f(D);
    describe(frames_, u, motion, describing, f);
    return detail::estimate_local(library_set, f, knn, options_.local_regression, options_.ridge,
                                  d2, order);
  };

  // Rigid motions at every gap frame (the frame set is observed through the gap).
  std::vector<RigidTransform> motion(static_cast<std::size_t>(L));
  for (Eigen::Index i = 0; i < L; ++i) {
    motion[static_cast<std::size_t>(i)] = fit_shape(local->shape, frames_, a + i, frame_set);
  }
  // Estimates at every query_stride-th gap frame and the last, interpolated between.
  const Eigen::Index stride = std::max<Eigen::Index>(1, options_.query_stride);
  std::vector<Eigen::Index> queries;
  for (Eigen::Index i = 0; i < L; i += stride) queries.push_back(i);
  if (queries.back() != L - 1) queries.push_back(L - 1);
  std::vector<Estimate> estimates(queries.size());
  for (std::size_t n = 0; n < queries.size(); ++n) {
    estimates[n] = estimate_at(a + queries[n], motion[static_cast<std::size_t>(queries[n])]);
  }
  GapPrediction out;
  out.positions.resize(L, 3);
  out.variance.resize(L);
  std::vector<Eigen::Vector3d> local_estimate(static_cast<std::size_t>(L));
  for (std::size_t n = 0; n < queries.size(); ++n) {
    const Eigen::Index i0 = queries[n];
    const Eigen::Index i1 = n + 1 < queries.size() ? queries[n + 1] : i0;
    for (Eigen::Index i = i0; i <= i1; ++i) {
      const double s = i1 > i0 ? static_cast<double>(i - i0) / static_cast<double>(i1 - i0) : 0.0;
      const Estimate& e0 = estimates[n];
      const Estimate& e1 = n + 1 < queries.size() ? estimates[n + 1] : estimates[n];
      local_estimate[static_cast<std::size_t>(i)] = (1.0 - s) * e0.local + s * e1.local;
      out.variance(i) = (1.0 - s) * e0.variance + s * e1.variance;
    }
  }

  // 4. Offsets at the observed ends (in the local frame, so they turn with the body).
  const auto end_offset = [&](Eigen::Index u) -> std::optional<Eigen::Vector3d> {
    if (u < 0 || u >= T || !marker_observed(frames_, u, j) ||
        !all_observed(frames_, u, frame_set) || !all_observed(frames_, u, describing)) {
      return std::nullopt;
    }
    const RigidTransform m = fit_shape(local->shape, frames_, u, frame_set);
    const Eigen::Vector3d seen = m.R.transpose() * (position(frames_, u, j) - m.t);
    return seen - estimate_at(u, m).local;
  };
  std::optional<Eigen::Vector3d> before = end_offset(a - 1);
  std::optional<Eigen::Vector3d> after = end_offset(b);
  if (!before) before = after;
  if (!after) after = before;
  for (Eigen::Index i = 0; i < L; ++i) {
    Eigen::Vector3d p = local_estimate[static_cast<std::size_t>(i)];
    if (before) {
      const double s = static_cast<double>(i + 1) / static_cast<double>(L + 1);
      p += (1.0 - s) * *before + s * *after;
    }
    out.positions.row(i) = motion[static_cast<std::size_t>(i)].apply(p).transpose();
  }
  return out;
}

}  // namespace markerfill::engine
