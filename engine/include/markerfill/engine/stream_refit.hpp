#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <vector>

#include "markerfill/engine/fixed_lag_smoother.hpp"
#include "markerfill/engine/frame_estimate.hpp"
#include "markerfill/engine/kalman_filter.hpp"
#include "markerfill/engine/subspace_model.hpp"
#include "markerfill/engine/training_stats.hpp"

namespace markerfill::engine {

using SharedFrame = std::shared_ptr<const Vector>;

// What a model track needs of the filler's settings, handed to every job as one value.
struct TrackSettings {
  bool keep_observed = true;    // OutputOptions::keep_observed: which frames get smoothed
  Eigen::Index lag_frames = 0;  // the filler's lag (the track's window length − 1)
};

// A model and the filter running on it, with the steps of the frames still in the smoothing
// window (steps, masks and coasted flags aligned, the oldest first at first_index).
struct ModelTrack {
  std::shared_ptr<SubspaceModel> model;  // const once the track serves
  std::optional<SubspaceKalmanFilter> filter;
  FixedLagSmoother smoother{0};  // its lag (set by run_refit) picks composing or a backward pass
  std::deque<std::vector<std::uint8_t>> masks;
  std::deque<std::uint8_t> coasted;
  std::int64_t first_index = 0;
  // Measured per-axis error variance (mm²) of the subspace estimate of a hidden marker.
  double error_variance = 0.0;
  double tolerance = 0.0;  // rank tolerance of the model (0 when the rank was fixed)
  TrackSettings settings;

  // Filters the next frame onto the end of the window; returns its step.
  const FilterStep& step(const Vector& frame);
  // For a new model catching up (on the job's thread or the filler's): step, then drop the
  // steps older than the last settings.lag_frames + 1, which no swap keeps. The same calls in
  // the same order whoever makes them, so a run and its reproduction agree to the bit.
  void catch_up(const Vector& frame);
  void pop();  // drops the oldest step
};

// The frames pushed after a job's snapshot, in order, handed from the filler's thread to the
// job's: the job filters them onto its new model, so a swap costs the filler's thread (the
// daemon's socket thread) almost nothing. Frames are immutable and shared; the inbox only
// orders and hands them over.
class FrameInbox {
 public:
  void put(SharedFrame frame);
  // No frame will be waited for any more (end of stream, result taken, filler destroyed);
  // put() still appends.
  void close();
  // Frame number `i` (0 = the first after the snapshot); null when the inbox is closed before
  // it came. When frame i has not come yet, waits until frame `wake_at` (≥ i) has, or the
  // inbox closes: put() wakes the waiter once per batch of frames rather than once per frame,
  // since each wake-up is paid for on the thread that puts (the daemon's socket thread; on a
  // VM, waking a halted vCPU can cost the waker milliseconds).
  SharedFrame wait_for(std::size_t i, std::size_t wake_at);
  // The frames from number `i` on (once the job is done).
  std::vector<SharedFrame> from(std::size_t i);
  // Whether a thread is blocked in wait_for (exposed for tests).
  [[nodiscard]] bool has_waiter();

 private:
  std::mutex mutex_;
  std::condition_variable arrived_;
  std::vector<SharedFrame> frames_;
  std::size_t waiting_for_ = no_waiter;  // the waiter's wake_at
  bool closed_ = false;

  static constexpr std::size_t no_waiter = static_cast<std::size_t>(-1);
};

// One model fit, run by the RefitLauncher (on another thread in markerfilld). The inputs are
// immutable frames and statistics nobody else touches while the job runs; the result is read
// by the filler only after the launcher's future is ready.
struct RefitJob {
  bool first = false;                    // the first model: fitted from `new_frames` (EM)
  std::vector<SharedFrame> new_frames;   // frames not in `stats` yet, in order (held out first)
  std::shared_ptr<TrainingStats> stats;  // null when refits are off
  std::vector<SharedFrame> window;       // frames to filter with the new model, in order
  std::int64_t window_first_index = 0;
  std::int64_t snapshot_index = 0;  // last frame the job knows
  ModelOptions model_options;
  std::vector<double> tolerance_candidates;
  // Frames after the snapshot; the job filters them up to frame index `filter_through`
  // (inclusive) before it returns, waiting for them (none when filter_through ≤ snapshot).
  std::shared_ptr<FrameInbox> inbox;
  std::int64_t filter_through = -1;
  TrackSettings track_settings;

  std::optional<ModelTrack> track;  // set when a model was fitted
};

// Cancellation of the fits run on this thread (markerfilld sets the flag at shutdown, so that
// no fit holds up its exit): while a scope is alive, run_refit checks its flag between its
// stages and gives up (no model) once it is set. One eigen-decomposition is not interrupted.
class ScopedRefitCancel {
 public:
  explicit ScopedRefitCancel(const std::atomic<bool>* cancel);
  ~ScopedRefitCancel();
  ScopedRefitCancel(const ScopedRefitCancel&) = delete;
  ScopedRefitCancel& operator=(const ScopedRefitCancel&) = delete;

 private:
  const std::atomic<bool>* previous_;
};

// Whether the flag of the innermost ScopedRefitCancel on this thread is set.
[[nodiscard]] bool refit_cancelled();

// Fits the job's model: a held-out fit (before the newest frames) chooses the rank tolerance
// among the candidates by the leave-one-marker-out error on those frames, and measures that
// error; the final model learns from every frame; the window is filtered with it.
// Returns whether a model was fitted (false when cancelled).
bool run_refit(RefitJob& job);

}  // namespace markerfill::engine
