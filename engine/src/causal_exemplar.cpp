#include "markerfill/engine/causal_exemplar.hpp"

#include <algorithm>
#include <cmath>

#include "exemplar_regression.hpp"
#include "markerfill/engine/rigid_transform.hpp"

namespace markerfill::engine {
namespace {

bool seen(const Vector& frame, Eigen::Index k) {
  return std::isfinite(frame(3 * k)) && std::isfinite(frame(3 * k + 1)) &&
         std::isfinite(frame(3 * k + 2));
}

bool all_seen(const Vector& frame, const std::vector<Eigen::Index>& markers) {
  return std::all_of(markers.begin(), markers.end(),
                     [&](Eigen::Index k) { return seen(frame, k); });
}

RigidTransform fit_shape(const Eigen::Matrix3Xd& shape, const Vector& frame,
                         const std::vector<Eigen::Index>& markers) {
  Eigen::Matrix3Xd to(3, shape.cols());
  for (Eigen::Index i = 0; i < shape.cols(); ++i) {
    to.col(i) = frame.segment<3>(3 * markers[static_cast<std::size_t>(i)]);
  }
  return fit_rigid(shape, to, Eigen::VectorXd::Ones(shape.cols()));
}

Eigen::Vector3d to_local(const RigidTransform& motion, const Eigen::Vector3d& p) {
  return motion.R.transpose() * (p - motion.t);
}

void describe(const Vector& frame, const RigidTransform& motion,
              const std::vector<Eigen::Index>& markers,
              Eigen::Ref<Eigen::RowVectorXd, 0, Eigen::InnerStride<>> out) {
  for (std::size_t i = 0; i < markers.size(); ++i) {
    out.segment<3>(3 * static_cast<Eigen::Index>(i)) =
        to_local(motion, frame.segment<3>(3 * markers[i])).transpose();
  }
}

}  // namespace

struct CausalExemplar::GapState {
  std::int64_t start = 0;
  std::vector<Eigen::Index> frame_set;   // ascending
  std::vector<Eigen::Index> describing;  // most rigid first
  Eigen::Matrix3Xd shape;                // the frame set at the gap's first frame
  std::vector<FramePtr> candidates;      // library frames before the gap
  std::size_t next_candidate = 0;
  Matrix raw;      // rows prepared so far: raw descriptions
  Matrix targets;  // and the marker's local positions
  Eigen::Index rows = 0;
  bool ready = false;
  bool failed = false;  // too small a library, or too few neighbours: not served
  detail::ExemplarLibrary library;
  Eigen::Index knn = 0;
  Eigen::Vector3d before = Eigen::Vector3d::Zero();
  bool have_local = false;
  Eigen::Vector3d last_local = Eigen::Vector3d::Zero();
  double last_variance = 0.0;
  std::int64_t last_query = -1;
};

CausalExemplar::CausalExemplar(Eigen::Index marker_count, CausalExemplarOptions options)
    : marker_count_(marker_count),
      options_(options),
      was_seen_(static_cast<std::size_t>(marker_count), 0) {
  options_.library_frames = std::max<Eigen::Index>(2, options_.library_frames);
  options_.frame_markers = std::max(3, options_.frame_markers);
  options_.describing_markers = std::max(options_.frame_markers, options_.describing_markers);
  options_.nearest_frames = std::max(2, options_.nearest_frames);
  options_.min_library_rows = std::max<Eigen::Index>(4, options_.min_library_rows);
}

CausalExemplar::~CausalExemplar() = default;
CausalExemplar::CausalExemplar(CausalExemplar&&) noexcept = default;
CausalExemplar& CausalExemplar::operator=(CausalExemplar&&) noexcept = default;

void CausalExemplar::start_gap(Eigen::Index j, const Vector& frame,
                               const CausalRelational& relational) {
  auto gap = std::make_unique<GapState>();
  gap->start = frames_ - 1;
  const CausalRelational::FramePtr& previous = relational.frame_at(gap->start - 1);
  std::vector<std::pair<double, Eigen::Index>> ranked;
  for (Eigen::Index k = 0; k < marker_count_; ++k) {
    if (k == j || !seen(frame, k) || (previous && !seen(*previous, k))) continue;
    const double v = relational.distance_variance(j, k);
    if (std::isfinite(v)) ranked.emplace_back(v, k);
  }
  std::sort(ranked.begin(), ranked.end());
  if (ranked.size() < 3) {
    gap->failed = true;
    gaps_.emplace(j, std::move(gap));
    return;
  }
  const std::size_t K = std::min(ranked.size(), static_cast<std::size_t>(options_.frame_markers));
  const std::size_t M =
      std::min(ranked.size(), static_cast<std::size_t>(options_.describing_markers));
  for (std::size_t i = 0; i < K; ++i) gap->frame_set.push_back(ranked[i].second);
  std::sort(gap->frame_set.begin(), gap->frame_set.end());
  for (std::size_t i = 0; i < M; ++i) gap->describing.push_back(ranked[i].second);
  gap->shape.resize(3, static_cast<Eigen::Index>(K));
  for (std::size_t i = 0; i < K; ++i) {
    gap->shape.col(static_cast<Eigen::Index>(i)) = frame.segment<3>(3 * gap->frame_set[i]);
  }
  for (const auto& [index, f] : library_) {
    if (index >= gap->start - options_.exclusion_frames) break;
    gap->candidates.push_back(f);
  }
  if (static_cast<Eigen::Index>(gap->candidates.size()) < options_.min_library_rows ||
      gap->start < options_.min_stream_frames) {
    gap->failed = true;
  } else {
    gap->raw.resize(static_cast<Eigen::Index>(gap->candidates.size()),
                    3 * static_cast<Eigen::Index>(M));
    gap->targets.resize(static_cast<Eigen::Index>(gap->candidates.size()), 3);
  }
  gaps_.emplace(j, std::move(gap));
}

void CausalExemplar::finish(GapState& gap, const CausalRelational&) const {
  if (gap.rows < options_.min_library_rows) {
    gap.failed = true;
  } else {
    detail::standardise(gap.raw.topRows(gap.rows), gap.library);
    gap.library.targets = gap.targets.topRows(gap.rows);
    gap.knn = std::min<Eigen::Index>(options_.nearest_frames, gap.rows / 2);
    gap.ready = true;
  }
  gap.raw.resize(0, 0);
  gap.targets.resize(0, 0);
  gap.candidates.clear();
  gap.candidates.shrink_to_fit();
}

void CausalExemplar::observe(const FramePtr& frame_ptr, const CausalRelational& relational,
                             std::vector<ExemplarSample>& samples,
                             std::vector<ExemplarGapClose>& closed) {
  const Vector& frame = *frame_ptr;
  const std::int64_t t = frames_++;
  Vector scratch;
  std::vector<Eigen::Index> order;
  const auto estimate = [&](const GapState& gap, const Vector& f, const RigidTransform& motion) {
    Eigen::RowVectorXd description(3 * static_cast<Eigen::Index>(gap.describing.size()));
    describe(f, motion, gap.describing, description);
    return detail::estimate_local(gap.library, description, gap.knn, true, options_.ridge, scratch,
                                  order);
  };
  const auto usable = [](const GapState& gap, const Vector& f) {
    return all_seen(f, gap.frame_set) && all_seen(f, gap.describing);
  };

  // Gaps that close here, and gaps that open.
  for (Eigen::Index k = 0; k < marker_count_; ++k) {
    const auto ks = static_cast<std::size_t>(k);
    const bool now = seen(frame, k);
    const auto found = gaps_.find(k);
    if (now && found != gaps_.end()) {
      const GapState& gap = *found->second;
      if (gap.ready && usable(gap, frame)) {
        const RigidTransform motion = fit_shape(gap.shape, frame, gap.frame_set);
        const detail::ExemplarEstimate e = estimate(gap, frame, motion);
        closed.push_back(ExemplarGapClose{k, gap.start, t, gap.before,
                                          to_local(motion, frame.segment<3>(3 * k)) - e.local});
      }
      gaps_.erase(found);
    } else if (!now && was_seen_[ks] != 0 && found == gaps_.end() &&
               static_cast<int>(gaps_.size()) < options_.max_gaps) {
      start_gap(k, frame, relational);
    }
    was_seen_[ks] = now ? 1 : 0;
  }

  // The library: every stride-th frame; full, it keeps every other one at twice the stride.
  if (t % stride_ == 0) {
    if (static_cast<Eigen::Index>(library_.size()) >= options_.library_frames) {
      stride_ *= 2;
      std::erase_if(library_, [&](const auto& entry) { return entry.first % stride_ != 0; });
    }
    if (t % stride_ == 0) library_.emplace_back(t, frame_ptr);
  }

  // Library rows of the gaps still being built, within the budget.
  Eigen::Index budget = options_.rows_per_push;
  for (auto& [j, gap_ptr] : gaps_) {
    GapState& gap = *gap_ptr;
    if (gap.ready || gap.failed) continue;
    const std::vector<Eigen::Index> only_j{j};
    while (budget > 0 && gap.next_candidate < gap.candidates.size()) {
      --budget;
      const Vector& f = *gap.candidates[gap.next_candidate++];
      if (!seen(f, j) || !usable(gap, f)) continue;
      const RigidTransform motion = fit_shape(gap.shape, f, gap.frame_set);
      describe(f, motion, gap.describing, gap.raw.row(gap.rows));
      gap.targets.row(gap.rows) = to_local(motion, f.segment<3>(3 * j)).transpose();
      ++gap.rows;
    }
    if (gap.next_candidate < gap.candidates.size()) continue;
    finish(gap, relational);
    if (!gap.ready) continue;
    // The offset at the last sighting (frame start − 1), as the offline predictor's end offset.
    const CausalRelational::FramePtr& last = relational.frame_at(gap.start - 1);
    if (last && seen(*last, j) && usable(gap, *last)) {
      const RigidTransform motion = fit_shape(gap.shape, *last, gap.frame_set);
      gap.before = to_local(motion, last->segment<3>(3 * j)) - estimate(gap, *last, motion).local;
    }
  }

  // Estimates: the gaps estimated longest ago first, at most estimates_per_push of them; the
  // others carry their last local position.
  std::vector<std::pair<std::int64_t, Eigen::Index>> due;
  for (const auto& [j, gap_ptr] : gaps_) {
    if (gap_ptr->ready && usable(*gap_ptr, frame)) due.emplace_back(gap_ptr->last_query, j);
  }
  std::sort(due.begin(), due.end());
  int queries = 0;
  for (std::size_t n = 0; n < due.size(); ++n) {
    const Eigen::Index j = due[n].second;
    GapState& gap = *gaps_.at(j);
    const bool stale = !gap.have_local || t - gap.last_query >= options_.estimate_stride_frames;
    const bool query = stale && queries < options_.estimates_per_push;
    if (query) ++queries;
    if (!query && !gap.have_local) continue;
    const RigidTransform motion = fit_shape(gap.shape, frame, gap.frame_set);
    if (query) {
      const detail::ExemplarEstimate e = estimate(gap, frame, motion);
      gap.last_local = e.local;
      gap.last_variance = e.variance;
      gap.last_query = t;
      gap.have_local = true;
    }
    ExemplarSample s;
    s.marker = j;
    // The offset at the last sighting fades: it is the local deviation of that moment.
    const double age = static_cast<double>(t - gap.start);
    const double keep =
        options_.offset_decay_frames > 0.0 ? std::exp(-age / options_.offset_decay_frames) : 1.0;
    s.position = motion.apply(gap.last_local + keep * gap.before);
    s.variance = gap.last_variance;
    s.rotation = motion.R;
    samples.push_back(s);
  }
}

}  // namespace markerfill::engine
