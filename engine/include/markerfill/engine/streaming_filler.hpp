#pragma once

#include <cstdint>
#include <deque>
#include <functional>
#include <future>
#include <memory>
#include <optional>
#include <vector>

#include "markerfill/engine/fixed_lag_smoother.hpp"
#include "markerfill/engine/frame_estimate.hpp"
#include "markerfill/engine/kalman_filter.hpp"
#include "markerfill/engine/subspace_model.hpp"
#include "markerfill/engine/training_stats.hpp"

namespace markerfill::engine {

struct StreamingOptions {
  Eigen::Index warmup_frames = 240;  // frames before the first model is fitted
  Eigen::Index lag_frames = 30;      // fixed lag of the smoothed output
  ModelOptions model;
  OutputOptions output;
  // Keep learning: every refit_interval_frames frames (0 = never) the statistics of every
  // frame seen so far are snapshot and a new model is fitted from them; it replaces the
  // current one refit_delay_frames frames later. The schedule depends only on frame counts,
  // so a refit computed on another thread gives the same output as one computed inline.
  Eigen::Index refit_interval_frames = 0;
  Eigen::Index refit_delay_frames = 0;
  // A refit costs O(D³) (eigen-decomposition) plus re-filtering the window; with this set,
  // interval and delay grow with (coordinates / 150)³ for streams of more than 50 markers, so
  // the refit work per frame stays bounded (measured: 200 markers refitted every 0.25 s ran
  // at 156 frames/s end to end).
  bool scale_refit_with_size = true;
  // Residual test: ρ = mean squared residual of the observed coordinates after the update
  // (the part of the frame the subspace cannot explain), scaled by the training residual
  // variance. When ρ exceeds residual_test_threshold × the median ρ of recent frames, the
  // missing markers of that frame are filled by the local predictor instead (0 = off).
  // Relative to the recent median because the training residual understates the residual
  // of new frames for high ranks. The local predictor is far worse than a mediocre subspace
  // fit (measured on hdm05 with 1 s gaps: an absolute threshold of 25 fired on 4 % of frames
  // and made the error 5× worse; 25 × median still 4×), so the default only catches gross
  // failures: at 400 it fired on none of the hdm05 / camargo / tennis test gaps.
  double residual_test_threshold = 400.0;
};

// The settings markerfilld uses for a stream of the given rate (0 = unknown: 120 Hz assumed):
// 2 s warm-up, the given lag, refit every 0.25 s from everything seen so far, swapped in
// 0.1 s after the snapshot (both scaled up for large marker sets), rank capped at 100
// (the per-frame cost is O(d³) whenever the set of missing markers changes).
StreamingOptions streaming_defaults(double rate_hz, double lag_s);

// Runs a model fit, possibly on another thread. The default runs it inline when its result
// is needed.
using RefitLauncher = std::function<std::future<std::optional<SubspaceModel>>(
    std::function<std::optional<SubspaceModel>()>)>;

// One output frame of the streaming filler (live or smoothed).
struct StreamFrame {
  std::int64_t index = 0;             // 0-based position of the input frame in the stream
  Vector positions;                   // D; NaN where there is no estimate
  std::vector<SampleState> states;    // N
  Vector sd;                          // N; 1σ of filled samples, NaN elsewhere
  std::vector<std::uint8_t> predictors;  // N; PredictorBits per marker (empty = subspace)
  bool warming_up = false;            // no model yet: passed through unfilled
  bool local_fill = false;            // the subspace failed the residual test: filled samples
                                      // come from the local predictor (rigid translation)
  std::uint32_t model_version = 0;    // 0 = no model
};

// The streaming computation shared by markerfilld and `markerfill fill --lag`: learn the model
// from the first warmup_frames frames, then forward-filter every frame (live output, no added
// delay) and smooth with a fixed lag (smoothed output, lag_frames behind). Every input frame
// yields exactly one live frame (from push) and, eventually, one smoothed frame, in order.
class StreamingFiller {
 public:
  StreamingFiller(Eigen::Index coordinate_count, StreamingOptions options,
                  RefitLauncher launcher = {});

  // Pushes frame `index = frames_pushed()`; returns its live output and appends every smoothed
  // frame that became final to `smoothed` (a burst when the first model is fitted).
  StreamFrame push(const Eigen::Ref<const Vector>& frame, std::vector<StreamFrame>& smoothed);

  // End of stream: appends the remaining smoothed frames (smoothed with what is there).
  void flush(std::vector<StreamFrame>& smoothed);

  [[nodiscard]] std::int64_t frames_pushed() const { return pushed_; }
  [[nodiscard]] const std::shared_ptr<const SubspaceModel>& model() const { return model_; }
  [[nodiscard]] const StreamingOptions& options() const { return options_; }
  [[nodiscard]] std::int64_t local_fill_frames() const { return local_fill_frames_; }
  [[nodiscard]] std::uint32_t refits() const { return model_versions_ > 0 ? model_versions_ - 1 : 0; }

 private:
  struct Pending {
    std::int64_t index = 0;
    Vector frame;
    std::vector<std::uint8_t> mask;
    bool coasted = false;
    bool local_fill = false;
    Vector local_positions;  // the local predictor's frame when local_fill
  };

  void start_model(std::vector<StreamFrame>& smoothed);
  void schedule_refit(std::int64_t index);
  void install_model(SubspaceModel model);
  void filter_frame(std::int64_t index, const Vector& frame, StreamFrame* live,
                    std::vector<StreamFrame>& smoothed);
  void emit_oldest(std::vector<StreamFrame>& smoothed);
  StreamFrame pass_through_frame(std::int64_t index, const Vector& frame, bool warming_up) const;

  Eigen::Index coordinate_count_;
  StreamingOptions options_;
  std::int64_t pushed_ = 0;
  std::uint32_t model_versions_ = 0;
  std::vector<Vector> warmup_;   // frames held until the first model exists
  std::int64_t warmup_first_index_ = 0;
  std::shared_ptr<const SubspaceModel> model_;
  std::optional<SubspaceKalmanFilter> filter_;
  FixedLagSmoother smoother_;
  std::deque<Pending> pending_;  // input frames matching the smoother's window

  // Local predictor: every marker moves with the centroid of the markers observed now.
  double residual_ratio(const Vector& frame, const std::vector<std::uint8_t>& mask,
                        const Vector& x) const;
  bool residual_test_failed(double ratio);
  Vector local_prediction(const Vector& frame, const std::vector<std::uint8_t>& mask) const;
  Vector last_output_;  // previous live output positions (all finite once a model exists)
  std::int64_t local_fill_frames_ = 0;
  std::vector<double> ratio_history_;  // ring of recent ρ
  std::size_t ratio_next_ = 0;

  RefitLauncher launcher_;
  TrainingStats stats_;
  std::int64_t next_refit_at_ = 0;          // frame index at which the next snapshot is taken
  std::int64_t swap_at_ = -1;               // frame index before which the pending refit lands
  std::future<std::optional<SubspaceModel>> refit_;
};

}  // namespace markerfill::engine
