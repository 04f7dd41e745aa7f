#include "markerfill/engine/streaming_fill.hpp"

#include <algorithm>
#include <cmath>

namespace markerfill::engine {

StreamingOptions stream_settings(const StreamSettings& settings) {
  const double rate = settings.rate_hz > 0.0 ? settings.rate_hz : 120.0;
  StreamingOptions options;
  options.warmup_frames = settings.warmup_frames
                              ? std::max<Eigen::Index>(1, *settings.warmup_frames)
                              : std::max<Eigen::Index>(1, std::lround(2.0 * rate));
  options.lag_frames = settings.lag_frames
                           ? std::max<Eigen::Index>(0, *settings.lag_frames)
                           : std::max<Eigen::Index>(0, std::lround(settings.lag_s * rate));
  if (settings.refit) {
    options.refit_interval_frames = std::max<Eigen::Index>(1, std::lround(0.25 * rate));
    options.refit_delay_frames = std::max<Eigen::Index>(0, std::lround(0.1 * rate));
  } else {
    options.refit_interval_frames = 0;
    options.refit_delay_frames = 0;
  }
  options.first_fit_delay_frames = std::max<Eigen::Index>(0, std::lround(0.1 * rate));
  options.exemplar.offset_decay_frames = 2.0 * rate;
  options.exemplar.min_stream_frames = std::lround(10.0 * rate);
  options.exemplar.estimate_stride_frames = std::max<Eigen::Index>(1, std::lround(rate / 80.0));
  // Library rows for new gaps: a budget per second of stream, so a frame's share shrinks with
  // the rate (docs/streaming.md, "Causal relational and exemplar fills").
  options.exemplar.rows_per_push = std::max<Eigen::Index>(64, std::lround(30000.0 / rate));
  options.model = settings.model;
  // The per-frame cost is O(d³) whenever the set of missing markers changes (and, with the
  // smoother composing, on every frame near a gap), so the rank is capped by a compute budget
  // per second of stream, d³ · rate ≤ 2.7·10⁷: d ≤ 30 at 1 000 Hz, 48 at 240 Hz, 60 at 120 Hz,
  // and never above 100; uncapped, a 1 000 Hz stream's step took most of its frame period
  // (docs/streaming.md, "Engine step").
  if (options.model.max_rank == 0) {
    options.model.max_rank = std::min<Eigen::Index>(
        100, static_cast<Eigen::Index>(std::floor(std::cbrt(2.7e7 / rate) + 1e-9)));
  }
  if (settings.model_rank_given) options.tolerance_candidates.clear();
  options.output = settings.output;
  options.never_block = settings.never_block;
  return options;
}

StreamingOptions streaming_defaults(double rate_hz, double lag_s) {
  StreamSettings settings;
  settings.rate_hz = rate_hz;
  settings.lag_s = lag_s;
  return stream_settings(settings);
}

FillResult fill_streaming(const FrameMatrix& frames, const StreamingOptions& options,
                          FillReport* report, const StreamProgress& progress,
                          RefitLauncher launcher) {
  const Eigen::Index T = frames.rows();
  const Eigen::Index N = frames.cols() / 3;
  StreamingFiller filler(frames.cols(), options, std::move(launcher));
  FillResult result;
  result.positions.resize(T, 3 * N);
  result.states.assign(static_cast<std::size_t>(T * N), SampleState::missing);
  result.predictors.assign(static_cast<std::size_t>(T * N), predictor_none);
  result.sd.resize(T, N);
  std::vector<StreamFrame> smoothed;
  auto drain = [&]() {
    for (StreamFrame& f : smoothed) {
      result.positions.row(f.index) = f.positions.transpose();
      result.sd.row(f.index) = f.sd.transpose();
      const auto at = static_cast<std::ptrdiff_t>(f.index * N);
      std::copy(f.states.begin(), f.states.end(), result.states.begin() + at);
      if (static_cast<Eigen::Index>(f.predictors.size()) == N) {
        std::copy(f.predictors.begin(), f.predictors.end(), result.predictors.begin() + at);
      }
    }
    smoothed.clear();
  };
  for (Eigen::Index t = 0; t < T; ++t) {
    filler.push(frames.row(t).transpose(), smoothed);
    drain();
    if (progress) progress(t + 1, T);
  }
  filler.flush(smoothed);
  drain();
  if (report != nullptr) {
    *report = FillReport{};
    report->model = filler.model();
    if (filler.model()) report->tolerance = filler.tolerance();
    for (SampleState s : result.states) {
      report->filled_samples += s == SampleState::filled || s == SampleState::coasted;
      report->unfillable_samples += s == SampleState::unfillable || s == SampleState::missing;
    }
  }
  return result;
}

}  // namespace markerfill::engine
