#include "markerfill/engine/streaming_filler.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

namespace markerfill::engine {
namespace {

constexpr double nan = std::numeric_limits<double>::quiet_NaN();
constexpr double infinity = std::numeric_limits<double>::infinity();

bool seen(const Vector& frame, Eigen::Index k) {
  return std::isfinite(frame(3 * k)) && std::isfinite(frame(3 * k + 1)) &&
         std::isfinite(frame(3 * k + 2));
}

}  // namespace

StreamingFiller::StreamingFiller(Eigen::Index coordinate_count, StreamingOptions options,
                                 RefitLauncher launcher)
    : coordinate_count_(coordinate_count),
      marker_count_(coordinate_count / 3),
      options_(std::move(options)),
      launcher_(std::move(launcher)),
      relational_(coordinate_count / 3,
                  [this] {
                    CausalRelationalOptions relational = options_.relational;
                    relational.lookahead_frames =
                        std::max(relational.lookahead_frames, options_.lag_frames);
                    return relational;
                  }()),
      exemplar_(coordinate_count / 3, options_.exemplar),
      gap_close_evidence_(std::make_shared<GapCloseEvidence>()),
      live_fusion_(coordinate_count / 3, options_.fuse_relational, gap_close_evidence_, true),
      smoothed_fusion_(coordinate_count / 3, options_.fuse_relational, gap_close_evidence_, false) {
  if (options_.warmup_frames < 1) options_.warmup_frames = 1;
  options_.catch_up_steps = std::max<Eigen::Index>(0, options_.catch_up_steps);
  if (options_.scale_refit_with_size && coordinate_count > 150) {
    const double ratio = static_cast<double>(coordinate_count) / 150.0;
    const double factor = ratio * ratio * ratio;
    auto scale = [factor](Eigen::Index& frames) {
      frames = static_cast<Eigen::Index>(std::lround(static_cast<double>(frames) * factor));
    };
    scale(options_.refit_interval_frames);
    scale(options_.refit_delay_frames);
    // The first fit happens once: its delay grows only linearly, so large marker sets are not
    // left to the relational fill for seconds.
    options_.first_fit_delay_frames = static_cast<Eigen::Index>(
        std::lround(static_cast<double>(options_.first_fit_delay_frames) * ratio));
  }
  if (options_.refit_interval_frames > 0)
    stats_ = std::make_shared<TrainingStats>(coordinate_count);
  if (!launcher_) {
    launcher_ = [](std::function<std::optional<SubspaceModel>()> fit) {
      return std::async(std::launch::deferred, std::move(fit));
    };
  }
  next_first_fit_at_ = options_.warmup_frames - 1;
}

// A running job may be waiting for frames: it returns once its inbox is closed (and the
// future's destructor waits for it).
StreamingFiller::~StreamingFiller() {
  if (job_ && job_->inbox) job_->inbox->close();
}

std::int64_t StreamingFiller::next_snapshot_frame() const {
  constexpr std::int64_t never = std::numeric_limits<std::int64_t>::max();
  if (!options_.forced_schedule.empty()) {
    return forced_next_ < options_.forced_schedule.size()
               ? options_.forced_schedule[forced_next_].snapshot_frame
               : never;
  }
  if (!active_) return next_first_fit_at_;
  return options_.refit_interval_frames > 0 ? next_refit_at_ : never;
}

void StreamingFiller::launch(std::int64_t index, bool first) {
  auto job = std::make_shared<RefitJob>();
  job->first = first;
  job->new_frames = std::move(unlearned_);
  unlearned_.clear();
  job->stats = stats_;
  job->window.reserve(pending_.size());
  for (const Pending& p : pending_) job->window.push_back(p.frame);
  job->window_first_index = pending_.empty() ? index + 1 : pending_.front().index;
  job->snapshot_index = index;
  job->model_options = options_.model;
  if (first) {
    job->model_options.em_iterations =
        std::min(job->model_options.em_iterations, options_.first_fit_em_iterations);
  }
  job->tolerance_candidates = options_.tolerance_candidates;
  job->track_settings = TrackSettings{options_.output.keep_observed, options_.lag_frames};
  job_late_ = false;
  swap_not_before_ = 0;
  // The job itself filters the frames that arrive before its swap frame, but for the last
  // 4 × catch_up_steps (this thread catches up on those at catch_up_steps per push): a fit that
  // finishes just in time is not late, and the swap costs this thread a few filter steps.
  // A recorded schedule swaps at its recorded frame: the job filters every frame before it.
  std::int64_t filter_through = index;
  if (!options_.forced_schedule.empty()) {
    swap_not_before_ = options_.forced_schedule[forced_next_].first_frame;
    ++forced_next_;
    take_at_ = std::max<std::int64_t>(index + 1, swap_not_before_);
    filter_through = take_at_ - 1;
  } else {
    const Eigen::Index delay =
        first ? options_.first_fit_delay_frames : options_.refit_delay_frames;
    take_at_ = index + std::max<Eigen::Index>(1, delay);
    filter_through = std::max<std::int64_t>(index, take_at_ - 1 - 4 * options_.catch_up_steps);
  }
  job->inbox = std::make_shared<FrameInbox>();
  job->filter_through = filter_through;
  refit_ = launcher_([job]() -> std::optional<SubspaceModel> {
    if (run_refit(*job)) return SubspaceModel{};
    return std::nullopt;
  });
  job_ = std::move(job);
  // A failed first fit is retried one warm-up later; refits follow every interval.
  if (first) next_first_fit_at_ = index + options_.warmup_frames;
  next_refit_at_ = index + options_.refit_interval_frames;
}

void StreamingFiller::take_result(bool wait) {
  if (!wait && options_.never_block &&
      refit_.wait_for(std::chrono::seconds(0)) == std::future_status::timeout) {
    if (!job_late_) ++late_swaps_;
    job_late_ = true;
    return;
  }
  // Waiting here means the frames the job waits for have all been put, or none will come.
  job_->inbox->close();
  const bool fitted = refit_.get().has_value();
  backlog_.clear();
  if (fitted && job_->track) {
    shadow_ = std::move(job_->track);
    shadow_snapshot_ = job_->snapshot_index;
    shadow_late_ = job_late_;
    // The frames after the last one the job filtered are caught up on here.
    std::int64_t next = shadow_->first_index + static_cast<std::int64_t>(shadow_->masks.size());
    for (SharedFrame& f :
         job_->inbox->from(static_cast<std::size_t>(next - job_->snapshot_index - 1)))
      backlog_.emplace_back(next++, std::move(f));
  }
  job_.reset();
}

void StreamingFiller::advance_shadow(std::int64_t, bool all) {
  Eigen::Index steps = all ? std::numeric_limits<Eigen::Index>::max() : options_.catch_up_steps;
  while (steps-- > 0 && !backlog_.empty()) {
    shadow_->catch_up(*backlog_.front().second);
    backlog_.pop_front();
  }
}

void StreamingFiller::swap_in(std::int64_t index) {
  const std::int64_t first_pending = pending_.empty() ? index : pending_.front().index;
  while (shadow_->first_index < first_pending && !shadow_->masks.empty()) shadow_->pop();
  shadow_->model->version = ++model_versions_;
  active_ = std::move(shadow_);
  shadow_.reset();
  model_ = active_->model;
  schedule_.push_back(ModelSpan{model_versions_, index, shadow_snapshot_});
  // A late refit means fits take longer than the schedule allows: the next snapshot waits as
  // long again, so the fits use at most about half of a core and the model refits less often.
  if (shadow_late_ && options_.forced_schedule.empty()) {
    next_refit_at_ = std::max(next_refit_at_, index + (index - shadow_snapshot_));
  }
  shadow_late_ = false;
  if (!stats_) unlearned_.clear();  // no refits: nothing more to learn
}

StreamFrame StreamingFiller::unfilled_frame(std::int64_t index, const Vector& frame) const {
  const Eigen::Index N = marker_count_;
  StreamFrame out;
  out.index = index;
  out.positions = frame;
  out.states.assign(static_cast<std::size_t>(N), SampleState::observed);
  out.sd = Vector::Constant(N, nan);
  out.warming_up = true;
  for (Eigen::Index k = 0; k < N; ++k) {
    if (!seen(frame, k)) {
      out.positions.segment(3 * k, 3).setConstant(nan);
      out.states[static_cast<std::size_t>(k)] = SampleState::missing;
    }
  }
  return out;
}

void StreamingFiller::fuse(StreamFusion& fusion, const Vector& frame, const Vector& relational,
                           const std::vector<double>& relational_var,
                           const std::vector<std::uint8_t>& relational_predictors,
                           const std::vector<ExemplarSample>& exemplar, bool trust_subspace,
                           StreamFrame& out) const {
  Vector exemplar_positions;
  std::vector<double> exemplar_spread;
  if (!exemplar.empty()) {
    exemplar_positions = Vector::Constant(coordinate_count_, nan);
    exemplar_spread.assign(static_cast<std::size_t>(marker_count_), infinity);
    for (const ExemplarSample& e : exemplar) {
      exemplar_positions.segment<3>(3 * e.marker) = e.position;
      exemplar_spread[static_cast<std::size_t>(e.marker)] = e.variance;
    }
  }
  fusion.fuse(frame, relational, relational_var, relational_predictors, exemplar_positions,
              exemplar_spread, active_ ? active_->error_variance : infinity, trust_subspace,
              out.positions, out.sd, out.states, out.predictors);
}

void StreamingFiller::correct_exemplar(const ExemplarGapClose& closed) {
  // As the offline predictor: offsets blended linearly from the start's to the end's, here over
  // the part of the gap still pending (the frames published before keep the start's offset).
  if (pending_.empty()) return;
  const std::int64_t first = std::max(closed.start, pending_.front().index);
  if (first >= closed.end) return;
  const double span = static_cast<double>(closed.end - first + 1);
  const Eigen::Vector3d change = closed.after - closed.before;
  for (Pending& p : pending_) {
    if (p.index < first || p.index >= closed.end) continue;
    const double s = static_cast<double>(p.index - first + 1) / span;
    for (ExemplarSample& e : p.exemplar) {
      if (e.marker == closed.marker) e.position += e.rotation * (s * change);
    }
  }
}

StreamFrame StreamingFiller::push(const Eigen::Ref<const Vector>& frame,
                                  std::vector<StreamFrame>& smoothed) {
  const std::int64_t index = pushed_++;
  const Eigen::Index N = marker_count_;
  const SharedFrame shared = std::make_shared<const Vector>(frame);
  const Vector& y = *shared;

  // Model changes land before this frame is used.
  if (job_ && index >= take_at_) take_result(false);
  if (shadow_) {
    advance_shadow(index, false);
    if (backlog_.empty() && index >= swap_not_before_) swap_in(index);
  }
  if (job_) {
    job_->inbox->put(shared);
  } else if (shadow_) {
    backlog_.emplace_back(index, shared);
  }
  if (stats_ || !active_) unlearned_.push_back(shared);

  relational_.observe(shared);
  Pending pending;
  if (options_.fuse_exemplar && options_.fuse_relational) {
    exemplar_closed_.clear();
    exemplar_.observe(shared, relational_, pending.exemplar, exemplar_closed_);
    for (const ExemplarGapClose& closed : exemplar_closed_) correct_exemplar(closed);
  }
  pending.index = index;
  pending.frame = shared;
  pending.age.assign(static_cast<std::size_t>(N), 0);
  pending.forward = Vector::Constant(coordinate_count_, nan);
  pending.forward_var.assign(static_cast<std::size_t>(N), infinity);
  pending.forward_predictors.assign(static_cast<std::size_t>(N), predictor_none);
  for (Eigen::Index k = 0; k < N; ++k) {
    if (seen(y, k)) continue;
    const auto ks = static_cast<std::size_t>(k);
    Eigen::Vector3d p;
    std::int64_t age = 0;
    if (relational_.estimate_forward(k, y, p, pending.forward_var[ks],
                                     pending.forward_predictors[ks], age)) {
      pending.forward.segment<3>(3 * k) = p;
      pending.age[ks] = static_cast<std::int32_t>(std::min<std::int64_t>(age, 1 << 30));
    } else {
      pending.age[ks] = -1;
    }
  }

  StreamFrame live;
  if (active_) {
    const SubspaceModel& model = *active_->model;
    const FilterStep& step = active_->step(y);
    const std::vector<std::uint8_t>& mask = active_->masks.back();
    const std::vector<std::uint8_t> need = markers_to_estimate(model, mask, options_.output);
    bool any_missing = false;
    for (std::size_t k = 0; k < mask.size(); ++k)
      any_missing = any_missing || (need[k] != 0 && mask[k] == 0);
    // ρ is tracked on every 8th frame and on every frame with a gap (O(D·d) each).
    if (options_.residual_test_threshold > 0.0 && !step.coasted &&
        (any_missing || index % 8 == 0)) {
      const double ratio = residual_ratio(y, mask, step.x_post);
      pending.local_fill = residual_test_failed(ratio) && any_missing;
      if (pending.local_fill) ++local_fill_frames_;
    }
    Vector variance = Vector::Zero(coordinate_count_);
    const Matrix U = estimate_directions(model, need);
    if (U.cols() > 0) {
      const Matrix PU = step.matrices->P_post * U;
      variance = (U.array() * PU.array()).colwise().sum().transpose();
    }
    live.index = index;
    live.positions.resize(coordinate_count_);
    live.states.resize(static_cast<std::size_t>(N));
    live.sd.resize(N);
    live.model_version = model.version;
    write_estimate(model, y, mask, need, step.x_post, variance, step.coasted, options_.output,
                   live.positions, live.states.data(), live.sd);
    live.local_fill = pending.local_fill;
  } else {
    live = unfilled_frame(index, y);
  }
  fuse(live_fusion_, y, pending.forward, pending.forward_var, pending.forward_predictors,
       pending.exemplar, active_ && !pending.local_fill, live);

  pending_.push_back(std::move(pending));
  while (static_cast<Eigen::Index>(pending_.size()) > options_.lag_frames) emit_oldest(smoothed);
  if (!job_ && !shadow_ && index >= next_snapshot_frame()) launch(index, !active_);
  return live;
}

void StreamingFiller::emit_oldest(std::vector<StreamFrame>& smoothed) {
  const Pending& p = pending_.front();
  const Eigen::Index N = marker_count_;
  const Vector& y = *p.frame;
  const bool subspace = active_ && active_->first_index == p.index && !active_->masks.empty();
  StreamFrame out;
  if (subspace) {
    const SubspaceModel& model = *active_->model;
    const std::vector<std::uint8_t>& mask = active_->masks.front();
    const std::vector<std::uint8_t> need = markers_to_estimate(model, mask, options_.output);
    bool any = false;
    for (std::uint8_t n : need) any = any || n != 0;
    out.index = p.index;
    out.positions.resize(coordinate_count_);
    out.states.resize(static_cast<std::size_t>(N));
    out.sd.resize(N);
    out.model_version = model.version;
    Vector x;
    Vector variance;
    if (any) {
      x = active_->smoother.oldest_state();
      variance = active_->smoother.oldest_variance(estimate_directions(model, need));
    }
    write_estimate(model, y, mask, need, x, variance, active_->coasted.front() != 0,
                   options_.output, out.positions, out.states.data(), out.sd);
    out.local_fill = p.local_fill;
  } else {
    out = unfilled_frame(p.index, y);
  }

  // Causal fills: the forward one, cross-faded with the backward one from the frame where the
  // gap closes when that frame is in the window.
  Vector relational = p.forward;
  std::vector<double> relational_var = p.forward_var;
  std::vector<std::uint8_t> relational_predictors = p.forward_predictors;
  for (Eigen::Index k = 0; k < N; ++k) {
    const auto ks = static_cast<std::size_t>(k);
    if (p.age[ks] == 0) continue;
    Eigen::Vector3d back;
    double back_var = infinity;
    std::uint8_t back_predictors = predictor_none;
    std::int64_t back_age = 0;
    if (!relational_.estimate_backward(k, p.index, back, back_var, back_predictors, back_age))
      continue;
    Eigen::Vector3d both = back;
    double both_var = back_var;
    if (p.age[ks] > 0 && std::isfinite(relational_var[ks])) {
      blend_bidirectional(relational.segment<3>(3 * k), relational_var[ks], p.age[ks], back,
                          back_var, back_age, both, both_var);
      back_predictors |= relational_predictors[ks];
    }
    relational.segment<3>(3 * k) = both;
    relational_var[ks] = both_var;
    relational_predictors[ks] = back_predictors;
  }
  fuse(smoothed_fusion_, y, relational, relational_var, relational_predictors, p.exemplar,
       subspace && !p.local_fill, out);
  smoothed.push_back(std::move(out));
  if (subspace) active_->pop();
  pending_.pop_front();
}

void StreamingFiller::flush(std::vector<StreamFrame>& smoothed) {
  // Only a first model is waited for (it fills the whole window); a refit in progress stays
  // pending and swaps in later if more frames come.
  if (job_ && !active_) take_result(true);
  if (shadow_ && !active_) {
    advance_shadow(pushed_, true);
    swap_in(pushed_);
  }
  while (!pending_.empty()) emit_oldest(smoothed);
}

double StreamingFiller::residual_ratio(const Vector& frame, const std::vector<std::uint8_t>& mask,
                                       const Vector& x) const {
  const SubspaceModel& model = *active_->model;
  double sum = 0.0;
  int count = 0;
  for (std::size_t k = 0; k < mask.size(); ++k) {
    if (mask[k] == 0) continue;
    const Eigen::Index r = 3 * static_cast<Eigen::Index>(k);
    const Eigen::Vector3d fitted = model.mean.segment(r, 3) + model.basis.middleRows(r, 3) * x;
    for (Eigen::Index a = 0; a < 3; ++a) {
      const double e = frame(r + a) - fitted(a);
      sum += e * e / std::max(model.residual_variance(r + a), model.sigma_r);
      ++count;
    }
  }
  return count > 0 ? sum / count : 0.0;
}

bool StreamingFiller::residual_test_failed(double ratio) {
  constexpr std::size_t history = 256;
  bool failed = false;
  if (ratio_history_.size() >= 32) {
    std::vector<double> sorted = ratio_history_;
    std::nth_element(sorted.begin(),
                     sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2), sorted.end());
    const double median = sorted[sorted.size() / 2];
    // ρ ≈ 1 is a residual at the training level; a near-zero median (rank close to the
    // number of coordinates) must not make every small residual look like a failure.
    failed = ratio > options_.residual_test_threshold * std::max(median, 1.0);
  }
  if (!failed) {
    if (ratio_history_.size() < history) {
      ratio_history_.push_back(ratio);
    } else {
      ratio_history_[ratio_next_] = ratio;
      ratio_next_ = (ratio_next_ + 1) % history;
    }
  }
  return failed;
}

}  // namespace markerfill::engine
