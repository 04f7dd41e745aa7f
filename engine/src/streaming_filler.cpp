#include "markerfill/engine/streaming_filler.hpp"

#include <algorithm>
#include <cmath>

namespace markerfill::engine {

StreamingOptions streaming_defaults(double rate_hz, double lag_s) {
  const double rate = rate_hz > 0.0 ? rate_hz : 120.0;
  StreamingOptions options;
  options.warmup_frames = std::max<Eigen::Index>(1, std::lround(2.0 * rate));
  options.lag_frames = std::max<Eigen::Index>(0, std::lround(lag_s * rate));
  options.refit_interval_frames = std::max<Eigen::Index>(1, std::lround(0.25 * rate));
  options.refit_delay_frames = std::max<Eigen::Index>(0, std::lround(0.1 * rate));
  options.model.max_rank = 100;
  return options;
}

StreamingFiller::StreamingFiller(Eigen::Index coordinate_count, StreamingOptions options,
                                 RefitLauncher launcher)
    : coordinate_count_(coordinate_count),
      options_(std::move(options)),
      smoother_(options_.lag_frames),
      launcher_(std::move(launcher)),
      stats_(options_.refit_interval_frames > 0 ? coordinate_count : 0) {
  if (options_.warmup_frames < 1) options_.warmup_frames = 1;
  if (options_.scale_refit_with_size && coordinate_count > 150) {
    const double ratio = static_cast<double>(coordinate_count) / 150.0;
    const double factor = ratio * ratio * ratio;
    options_.refit_interval_frames = static_cast<Eigen::Index>(
        std::lround(static_cast<double>(options_.refit_interval_frames) * factor));
    options_.refit_delay_frames = static_cast<Eigen::Index>(
        std::lround(static_cast<double>(options_.refit_delay_frames) * factor));
  }
  if (!launcher_) {
    launcher_ = [](std::function<std::optional<SubspaceModel>()> fit) {
      return std::async(std::launch::deferred, std::move(fit));
    };
  }
}

void StreamingFiller::schedule_refit(std::int64_t index) {
  // Copying the statistics is O(D²); the fit (an eigen-decomposition, O(D³)) runs wherever the
  // launcher puts it.
  std::shared_ptr<const TrainingStats> snapshot = std::make_shared<const TrainingStats>(stats_);
  ModelOptions options = options_.model;
  refit_ = launcher_([snapshot, options]() { return fit_subspace(*snapshot, options); });
  swap_at_ = index + options_.refit_delay_frames;
}

void StreamingFiller::install_model(SubspaceModel model) {
  model.version = ++model_versions_;
  model_ = std::make_shared<const SubspaceModel>(std::move(model));
  filter_.emplace(model_);
  // Re-filter the frames still in the smoothing window with the new model, so the window
  // holds steps of one model only.
  smoother_.clear();
  for (Pending& p : pending_) {
    p.mask = observation_mask(*model_, p.frame);
    FilterStep step = filter_->step(p.frame, p.mask);
    p.coasted = step.coasted;
    smoother_.push(std::move(step));
  }
}

StreamFrame StreamingFiller::pass_through_frame(std::int64_t index, const Vector& frame,
                                                bool warming_up) const {
  const Eigen::Index N = coordinate_count_ / 3;
  StreamFrame out;
  out.index = index;
  out.positions = frame;
  out.states.assign(static_cast<std::size_t>(N), SampleState::observed);
  out.sd = Vector::Constant(N, std::nan(""));
  out.warming_up = warming_up;
  for (Eigen::Index k = 0; k < N; ++k) {
    const bool seen = std::isfinite(frame(3 * k)) && std::isfinite(frame(3 * k + 1)) &&
                      std::isfinite(frame(3 * k + 2));
    if (!seen) {
      out.positions.segment(3 * k, 3).setConstant(std::nan(""));
      out.states[static_cast<std::size_t>(k)] = SampleState::missing;
    }
  }
  return out;
}

StreamFrame StreamingFiller::push(const Eigen::Ref<const Vector>& frame,
                                  std::vector<StreamFrame>& smoothed) {
  const std::int64_t index = pushed_++;
  const Vector y = frame;
  if (options_.refit_interval_frames > 0) {
    if (refit_.valid() && index >= swap_at_) {
      std::optional<SubspaceModel> fitted = refit_.get();
      if (fitted && model_) install_model(std::move(*fitted));
    }
    stats_.add(y);
    if (model_ && !refit_.valid() && index >= next_refit_at_) {
      schedule_refit(index);
      next_refit_at_ = index + options_.refit_interval_frames;
    }
  }
  if (!model_) {
    if (warmup_.empty()) warmup_first_index_ = index;
    warmup_.push_back(y);
    StreamFrame live = pass_through_frame(index, y, true);
    if (static_cast<Eigen::Index>(warmup_.size()) >= options_.warmup_frames) start_model(smoothed);
    return live;
  }
  StreamFrame live;
  filter_frame(index, y, &live, smoothed);
  return live;
}

void StreamingFiller::start_model(std::vector<StreamFrame>& smoothed) {
  const Eigen::Index T = static_cast<Eigen::Index>(warmup_.size());
  FrameMatrix frames(T, coordinate_count_);
  for (Eigen::Index t = 0; t < T; ++t) frames.row(t) = warmup_[static_cast<std::size_t>(t)].transpose();
  std::optional<SubspaceModel> fitted = fit_subspace(frames, options_.model);
  if (!fitted) {
    // Nothing to learn from yet: these frames leave unfilled; try again after another window.
    for (Eigen::Index t = 0; t < T; ++t) {
      smoothed.push_back(
          pass_through_frame(warmup_first_index_ + t, warmup_[static_cast<std::size_t>(t)], true));
    }
    warmup_.clear();
    return;
  }
  fitted->version = ++model_versions_;
  model_ = std::make_shared<const SubspaceModel>(std::move(*fitted));
  filter_.emplace(model_);
  next_refit_at_ = pushed_ + options_.refit_interval_frames;
  std::vector<Vector> held = std::move(warmup_);
  warmup_.clear();
  for (Eigen::Index t = 0; t < T; ++t) {
    filter_frame(warmup_first_index_ + t, held[static_cast<std::size_t>(t)], nullptr, smoothed);
  }
}

double StreamingFiller::residual_ratio(const Vector& frame, const std::vector<std::uint8_t>& mask,
                                       const Vector& x) const {
  const SubspaceModel& model = *model_;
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
    std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2), sorted.end());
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

Vector StreamingFiller::local_prediction(const Vector& frame,
                                         const std::vector<std::uint8_t>& mask) const {
  Vector out = last_output_;
  Eigen::Vector3d now = Eigen::Vector3d::Zero();
  Eigen::Vector3d before = Eigen::Vector3d::Zero();
  int n = 0;
  for (std::size_t k = 0; k < mask.size(); ++k) {
    const Eigen::Index r = 3 * static_cast<Eigen::Index>(k);
    if (mask[k] == 0 || !last_output_.segment(r, 3).allFinite()) continue;
    now += frame.segment(r, 3);
    before += last_output_.segment(r, 3);
    ++n;
  }
  const Eigen::Vector3d shift = n > 0 ? Eigen::Vector3d((now - before) / n) : Eigen::Vector3d::Zero();
  for (std::size_t k = 0; k < mask.size(); ++k) {
    const Eigen::Index r = 3 * static_cast<Eigen::Index>(k);
    out.segment(r, 3) = mask[k] != 0 ? Eigen::Vector3d(frame.segment(r, 3))
                                     : Eigen::Vector3d(last_output_.segment(r, 3) + shift);
  }
  return out;
}

void StreamingFiller::filter_frame(std::int64_t index, const Vector& frame, StreamFrame* live,
                                   std::vector<StreamFrame>& smoothed) {
  const SubspaceModel& model = *model_;
  const Eigen::Index N = model.marker_count();
  std::vector<std::uint8_t> mask = observation_mask(model, frame);
  FilterStep step = filter_->step(frame, mask);
  const std::vector<std::uint8_t> need = markers_to_estimate(model, mask, options_.output);
  bool any_missing = false;
  for (std::size_t k = 0; k < mask.size(); ++k) any_missing = any_missing || (need[k] != 0 && mask[k] == 0);
  // The residual test needs a previous output to predict from, and only matters when
  // something is missing.
  // ρ is tracked on every 8th frame and on every frame with a gap (O(D·d) each).
  bool local = false;
  if (options_.residual_test_threshold > 0.0 && !step.coasted && (any_missing || index % 8 == 0)) {
    const double ratio = residual_ratio(frame, mask, step.x_post);
    local = residual_test_failed(ratio) && any_missing && last_output_.size() == frame.size();
  }
  Vector local_positions;
  if (local) {
    local_positions = local_prediction(frame, mask);
    ++local_fill_frames_;
  }

  {
    StreamFrame scratch;
    StreamFrame* out = live != nullptr ? live : &scratch;
    // Warm-up catch-up frames (no live output) only need positions, for the local predictor.
    Vector variance = Vector::Zero(3 * N);
    if (live != nullptr) {
      const Matrix U = estimate_directions(model, need);
      if (U.cols() > 0) {
        const Matrix PU = step.matrices->P_post * U;
        variance = (U.array() * PU.array()).colwise().sum().transpose();
      }
    }
    out->index = index;
    out->positions.resize(3 * N);
    out->states.resize(static_cast<std::size_t>(N));
    out->sd.resize(N);
    out->model_version = model.version;
    write_estimate(model, frame, mask, need, step.x_post, variance, step.coasted, options_.output,
                   out->positions, out->states.data(), out->sd);
    if (local) {
      for (Eigen::Index k = 0; k < N; ++k) {
        if (mask[static_cast<std::size_t>(k)] == 0 && need[static_cast<std::size_t>(k)] != 0) {
          out->positions.segment(3 * k, 3) = local_positions.segment(3 * k, 3);
        }
      }
      out->local_fill = true;
    }
    last_output_ = out->positions;
  }

  Pending pending;
  pending.index = index;
  pending.frame = frame;
  pending.mask = std::move(mask);
  pending.coasted = step.coasted;
  pending.local_fill = local;
  if (local) pending.local_positions = std::move(local_positions);
  pending_.push_back(std::move(pending));
  smoother_.push(std::move(step));
  if (smoother_.ready()) emit_oldest(smoothed);
}

void StreamingFiller::emit_oldest(std::vector<StreamFrame>& smoothed) {
  const SubspaceModel& model = *model_;
  const Eigen::Index N = model.marker_count();
  const Pending& p = pending_.front();
  const std::vector<std::uint8_t> need = markers_to_estimate(model, p.mask, options_.output);
  bool any = false;
  for (std::uint8_t n : need) any = any || n != 0;

  StreamFrame out;
  out.index = p.index;
  out.positions.resize(3 * N);
  out.states.resize(static_cast<std::size_t>(N));
  out.sd.resize(N);
  out.model_version = model.version;
  Vector x;
  Vector variance;
  if (any) {
    x = smoother_.oldest_state();
    variance = smoother_.oldest_variance(estimate_directions(model, need));
  }
  write_estimate(model, p.frame, p.mask, need, x, variance, p.coasted, options_.output,
                 out.positions, out.states.data(), out.sd);
  if (p.local_fill) {
    for (Eigen::Index k = 0; k < N; ++k) {
      if (p.mask[static_cast<std::size_t>(k)] == 0 && need[static_cast<std::size_t>(k)] != 0) {
        out.positions.segment(3 * k, 3) = p.local_positions.segment(3 * k, 3);
      }
    }
    out.local_fill = true;
  }
  smoothed.push_back(std::move(out));
  smoother_.pop();
  pending_.pop_front();
}

void StreamingFiller::flush(std::vector<StreamFrame>& smoothed) {
  if (!model_ && !warmup_.empty()) start_model(smoothed);
  while (!smoother_.empty()) emit_oldest(smoothed);
}

}  // namespace markerfill::engine
