#include "markerfill/engine/stream_refit.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>

namespace markerfill::engine {
namespace {

thread_local const std::atomic<bool>* refit_cancel_flag = nullptr;

bool seen(const Vector& frame, Eigen::Index k) {
  return std::isfinite(frame(3 * k)) && std::isfinite(frame(3 * k + 1)) &&
         std::isfinite(frame(3 * k + 2));
}

FrameMatrix stack(const std::vector<SharedFrame>& frames, std::size_t begin, std::size_t end) {
  const Eigen::Index D = frames.empty() ? 0 : frames.front()->size();
  FrameMatrix out(static_cast<Eigen::Index>(end - begin), D);
  for (std::size_t t = begin; t < end; ++t) {
    out.row(static_cast<Eigen::Index>(t - begin)) = frames[t]->transpose();
  }
  return out;
}

// Per-axis mean squared error of each hidden marker predicted from the others by the MAP
// projection (as project_observed) with the first `rank` components of `model`, on frames
// sampled from `frames`: one sum per candidate rank. O(samples·(D·d² + d³)).
std::vector<double> held_out_error(const SubspaceModel& model,
                                   const std::vector<Eigen::Index>& ranks,
                                   const std::vector<SharedFrame>& frames) {
  const Eigen::Index N = model.marker_count();
  const Eigen::Index d_max = model.rank();
  std::vector<double> sum(ranks.size(), 0.0);
  long count = 0;
  constexpr std::size_t max_frames = 32;
  constexpr int markers_per_frame = 4;
  const std::size_t stride = std::max<std::size_t>(1, frames.size() / max_frames);
  // Mean residual variance of a model truncated to rank r: the dropped components' variance
  // moves into the residual (unit-norm basis columns).
  const double D = static_cast<double>(model.coordinate_count());
  Eigen::Index next_marker = 0;
  for (std::size_t f = 0; f < frames.size(); f += stride) {
    const Vector& y = *frames[f];
    Matrix gram = Matrix::Zero(d_max, d_max);
    Vector rhs = Vector::Zero(d_max);
    std::vector<Eigen::Index> observed;
    for (Eigen::Index k = 0; k < N; ++k) {
      if (model.active_markers[static_cast<std::size_t>(k)] == 0 || !seen(y, k)) continue;
      observed.push_back(k);
      const Eigen::Ref<const Matrix> rows = model.basis.middleRows(3 * k, 3);
      gram.noalias() += rows.transpose() * rows;
      rhs.noalias() += rows.transpose() * (y.segment(3 * k, 3) - model.mean.segment(3 * k, 3));
    }
    if (observed.size() < 2) continue;
    for (int h = 0; h < markers_per_frame; ++h) {
      const Eigen::Index k = observed[static_cast<std::size_t>(
          next_marker++ % static_cast<Eigen::Index>(observed.size()))];
      const Eigen::Ref<const Matrix> rows = model.basis.middleRows(3 * k, 3);
      const Eigen::Vector3d centred = y.segment(3 * k, 3) - model.mean.segment(3 * k, 3);
      for (std::size_t c = 0; c < ranks.size(); ++c) {
        const Eigen::Index r = ranks[c];
        const Matrix rows_r = rows.leftCols(r);
        Matrix g = gram.topLeftCorner(r, r);
        g.noalias() -= rows_r.transpose() * rows_r;
        Vector b = rhs.head(r);
        b.noalias() -= rows_r.transpose() * centred;
        double dropped = 0.0;
        for (Eigen::Index j = r; j < d_max; ++j) dropped += model.component_variance(j);
        const double noise = std::max(model.sigma_r, model.residual_variance.mean() + dropped / D);
        g.diagonal() += noise * model.component_variance.head(r).cwiseInverse();
        const Vector x = g.ldlt().solve(b);
        const Eigen::Vector3d e = rows_r * x - centred;
        sum[c] += e.squaredNorm() / 3.0;
      }
      ++count;
    }
  }
  if (count == 0) return {};
  for (double& s : sum) s /= static_cast<double>(count);
  return sum;
}

std::optional<SubspaceModel> fit(const RefitJob& job, const std::vector<SharedFrame>& frames,
                                 std::size_t end, const ModelOptions& options) {
  if (job.first || !job.stats) {
    if (end == 0) return std::nullopt;
    return fit_subspace(stack(frames, 0, end), options);
  }
  return fit_subspace(*job.stats, options);
}

}  // namespace

ScopedRefitCancel::ScopedRefitCancel(const std::atomic<bool>* cancel)
    : previous_(refit_cancel_flag) {
  refit_cancel_flag = cancel;
}

ScopedRefitCancel::~ScopedRefitCancel() {
  refit_cancel_flag = previous_;
}

bool refit_cancelled() {
  return refit_cancel_flag != nullptr && refit_cancel_flag->load(std::memory_order_relaxed);
}

const FilterStep& ModelTrack::step(const Vector& frame) {
  std::vector<std::uint8_t> mask = observation_mask(*model, frame);
  FilterStep s = filter->step(frame, mask);
  // The frame's smoothed estimate is asked for when some marker needs an estimate; the
  // smoother keeps no compositions for frames that never are.
  bool smoothed = false;
  for (std::size_t k = 0; k < mask.size() && !smoothed; ++k)
    smoothed = needs_estimate(*model, mask, k, settings.keep_observed);
  coasted.push_back(s.coasted ? 1 : 0);
  masks.push_back(std::move(mask));
  smoother.push(std::move(s), smoothed);
  return smoother.newest();
}

void FrameInbox::put(SharedFrame frame) {
  bool wake = false;
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    frames_.push_back(std::move(frame));
    wake = waiting_for_ != no_waiter && waiting_for_ < frames_.size();
  }
  if (wake) arrived_.notify_one();
}

void FrameInbox::close() {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    closed_ = true;
  }
  arrived_.notify_all();
}

SharedFrame FrameInbox::wait_for(std::size_t i, std::size_t wake_at) {
  std::unique_lock<std::mutex> lock(mutex_);
  if (i >= frames_.size() && !closed_) {
    waiting_for_ = std::max(i, wake_at);
    arrived_.wait(lock, [&] { return waiting_for_ < frames_.size() || closed_; });
    waiting_for_ = no_waiter;
  }
  return i < frames_.size() ? frames_[i] : nullptr;
}

bool FrameInbox::has_waiter() {
  const std::lock_guard<std::mutex> lock(mutex_);
  return waiting_for_ != no_waiter;
}

std::vector<SharedFrame> FrameInbox::from(std::size_t i) {
  const std::lock_guard<std::mutex> lock(mutex_);
  if (i >= frames_.size()) return {};
  return {frames_.begin() + static_cast<std::ptrdiff_t>(i), frames_.end()};
}

void ModelTrack::catch_up(const Vector& frame) {
  (void)step(frame);
  // The swap keeps only the frames still in the filler's window, so older steps are dropped
  // as the track goes rather than all at once by the filler's thread at the swap.
  while (static_cast<Eigen::Index>(masks.size()) > settings.lag_frames + 1) pop();
}

void ModelTrack::pop() {
  smoother.pop();
  masks.pop_front();
  coasted.pop_front();
  ++first_index;
}

bool run_refit(RefitJob& job) {
  if (refit_cancelled()) return false;
  // Held-out split: the first model holds out the last quarter of the warm-up, a refit the
  // frames since the previous snapshot (never seen by any model yet).
  const std::size_t n = job.new_frames.size();
  const std::size_t held_from = job.first ? n - n / 4 : 0;
  const bool choose = !job.tolerance_candidates.empty() && !job.model_options.rank;
  ModelOptions options = job.model_options;
  std::vector<double> candidates = job.tolerance_candidates;
  std::sort(candidates.begin(), candidates.end());
  if (choose) options.tol = candidates.front();  // the largest rank; smaller ones truncate it

  double error_variance = std::numeric_limits<double>::quiet_NaN();
  double chosen_tol = job.model_options.rank ? 0.0 : job.model_options.tol;
  std::vector<SharedFrame> held(job.new_frames.begin() + static_cast<std::ptrdiff_t>(held_from),
                                job.new_frames.end());
  if (!held.empty()) {
    const std::optional<SubspaceModel> trial = fit(job, job.new_frames, held_from, options);
    if (refit_cancelled()) return false;
    if (trial) {
      std::vector<Eigen::Index> ranks;
      std::vector<double> tols;
      if (choose) {
        for (double tol : candidates) {
          Eigen::Index d = rank_for_tolerance(trial->singular_values, tol);
          if (options.max_rank > 0) d = std::min(d, options.max_rank);
          ranks.push_back(std::clamp<Eigen::Index>(d, 1, trial->rank()));
          tols.push_back(tol);
        }
      } else {
        ranks.push_back(trial->rank());
        tols.push_back(chosen_tol);
      }
      const std::vector<double> errors = held_out_error(*trial, ranks, held);
      if (!errors.empty()) {
        const std::size_t best = static_cast<std::size_t>(
            std::min_element(errors.begin(), errors.end()) - errors.begin());
        error_variance = errors[best];
        chosen_tol = tols[best];
      }
    }
  }
  if (job.stats) {
    // O(D²) per frame: thousands of frames of a large marker set take seconds.
    for (const SharedFrame& f : job.new_frames) {
      if (refit_cancelled()) return false;
      job.stats->add(*f);
    }
  }
  if (choose) options.tol = chosen_tol;
  if (refit_cancelled()) return false;
  std::optional<SubspaceModel> model = fit(job, job.new_frames, n, options);
  // Released now, on the job's thread and before it waits for new frames: often the last
  // references to thousands of frames, whose release would otherwise stall the filler's thread
  // at a swap or at the job's end (docs/streaming.md, "Daemon end to end").
  std::vector<SharedFrame>().swap(job.new_frames);
  std::vector<SharedFrame>().swap(held);
  if (!model || refit_cancelled()) return false;

  ModelTrack track;
  track.model = std::make_shared<SubspaceModel>(std::move(*model));
  track.filter.emplace(track.model);
  track.first_index = job.window_first_index;
  track.tolerance = chosen_tol;
  track.settings = job.track_settings;
  track.smoother = FixedLagSmoother(track.settings.lag_frames);
  // Without a measurement: the training residual (what the basis cannot explain).
  track.error_variance =
      std::isfinite(error_variance)
          ? error_variance
          : std::max(track.model->sigma_r, track.model->residual_variance.mean());
  for (const SharedFrame& f : job.window) {
    if (refit_cancelled()) return false;
    track.step(*f);
  }
  if (job.inbox) {
    // Woken once per inbox_batch_frames frames; the last batch ends at filter_through, so the
    // job is done as soon as that frame has come (and been filtered).
    constexpr std::int64_t inbox_batch_frames = 8;
    for (std::int64_t index = job.snapshot_index + 1; index <= job.filter_through; ++index) {
      const std::int64_t wake_at = std::min(index + inbox_batch_frames - 1, job.filter_through);
      const SharedFrame f =
          job.inbox->wait_for(static_cast<std::size_t>(index - job.snapshot_index - 1),
                              static_cast<std::size_t>(wake_at - job.snapshot_index - 1));
      if (refit_cancelled()) return false;
      if (!f) break;
      track.catch_up(*f);
    }
  }
  job.track = std::move(track);
  return true;
}

}  // namespace markerfill::engine
