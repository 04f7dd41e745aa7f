#pragma once

#include <cstdint>
#include <deque>
#include <functional>
#include <future>
#include <memory>
#include <optional>
#include <vector>

#include "markerfill/engine/causal_exemplar.hpp"
#include "markerfill/engine/causal_relational.hpp"
#include "markerfill/engine/fixed_lag_smoother.hpp"
#include "markerfill/engine/frame_estimate.hpp"
#include "markerfill/engine/kalman_filter.hpp"
#include "markerfill/engine/stream_fusion.hpp"
#include "markerfill/engine/stream_refit.hpp"
#include "markerfill/engine/subspace_model.hpp"
#include "markerfill/engine/training_stats.hpp"

namespace markerfill::engine {

// Which model version served which frames: version `version` (fitted from the frames up to
// snapshot_frame) served the frames from first_frame until the next span's first frame.
struct ModelSpan {
  std::uint32_t version = 0;
  std::int64_t first_frame = 0;
  std::int64_t snapshot_frame = 0;
};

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
  // A refit costs O(D³) (eigen-decomposition) plus filtering the window; with this set,
  // interval and delay grow with (coordinates / 150)³ for streams of more than 50 markers, so
  // the refit work per frame stays bounded (docs/streaming.md, "Choices measured and rejected").
  bool scale_refit_with_size = true;
  // Residual test: ρ = mean squared residual of the observed coordinates after the update
  // (the part of the frame the subspace cannot explain), scaled by the training residual
  // variance. When ρ exceeds residual_test_threshold × the median ρ of recent frames, the
  // missing markers of that frame are filled by the local predictor instead (0 = off).
  // Relative to the recent median because the training residual understates the residual
  // of new frames for high ranks. The local predictor is far worse than a mediocre subspace
  // fit, so the default only catches gross failures (docs/streaming.md, "Choices measured and
  // rejected").
  double residual_test_threshold = 400.0;
  // The first model is fitted through the RefitLauncher (off the caller's thread in
  // markerfilld) from the warm-up frames; its result is taken this many frames after the end
  // of the warm-up.
  Eigen::Index first_fit_delay_frames = 12;
  // EM passes of the first fit when the warm-up has too few complete frames (at most
  // model.em_iterations). EM on a warm-up of a few hundred frames converges slowly
  // (docs/streaming.md, "Model fits"); most of its gain is in the first passes, and the refits
  // replace the model from the pairwise moments.
  int first_fit_em_iterations = 5;
  // A new model first filters the frames that arrived after its snapshot, at most this many
  // per pushed frame besides the new one (so a swap never costs more than a few filter steps);
  // it serves from the first frame after it has caught up.
  Eigen::Index catch_up_steps = 3;
  // Rank tolerances the live model chooses among by held-out error (empty: model.tol).
  std::vector<double> tolerance_candidates{0.0025, 0.01, 0.03};
  // A refit (or the first fit) not finished at its swap frame: false = wait for it (the
  // output is then a function of the frames alone), true = postpone the swap to a later
  // frame and count it (late_swaps()); the frames never wait. After a late swap the next
  // snapshot is at least as many frames after the swap as that fit took (snapshot to swap), so
  // under load the model refits less often instead of fitting back to back.
  bool never_block = false;
  // Reproduce a recorded model schedule (model_schedule() of another run): snapshots are taken
  // and models swapped in exactly at these frames instead of the frame-count schedule.
  std::vector<ModelSpan> forced_schedule;
  CausalRelationalOptions relational;
  // false: once a model exists the subspace alone fills what it can (the published
  // streaming method); the relational fill serves only where the subspace has no estimate.
  bool fuse_relational = true;
  // The causal exemplar (nearest poses of the session so far) as a third predictor in the
  // fusion once its library holds enough frames (only with fuse_relational).
  bool fuse_exemplar = true;
  CausalExemplarOptions exemplar;
};

// The settings markerfilld uses for a stream of the given rate (0 = unknown: 120 Hz assumed):
// 2 s warm-up, the given lag, refit every 0.25 s from everything seen so far, swapped in
// 0.1 s after the snapshot (both scaled up for large marker sets), rank capped at 100.
// Same as stream_settings (streaming_fill.hpp) with only the rate and lag given.
StreamingOptions streaming_defaults(double rate_hz, double lag_s);

// Runs a model fit, possibly on another thread. The default runs it inline when its result
// is needed. A launcher must not wait for the fit before it returns: the fit may wait for
// frames pushed after its launch (its FrameInbox). The fit function stores the fitted model and its
// filtered window in the job it captures; the future's value only says whether a model was fitted
// (an empty model when so).
using RefitLauncher = std::function<std::future<std::optional<SubspaceModel>>(
    std::function<std::optional<SubspaceModel>()>)>;

// One output frame of the streaming filler (live or smoothed).
struct StreamFrame {
  std::int64_t index = 0;                // 0-based position of the input frame in the stream
  Vector positions;                      // D; NaN where there is no estimate
  std::vector<SampleState> states;       // N
  Vector sd;                             // N; per-axis 1σ of filled samples, NaN elsewhere
  std::vector<std::uint8_t> predictors;  // N; PredictorBits per marker
  bool warming_up = false;               // no model yet: filled by the relational predictor only
  bool local_fill = false;               // the subspace failed the residual test: filled samples
                                         // come from the relational predictor alone
  std::uint32_t model_version = 0;       // 0 = no model
};

// The streaming computation shared by markerfilld and `markerfill fill --lag`. Every frame is
// forward-filtered (live output, no added delay) and smoothed with a fixed lag (smoothed
// output, lag_frames behind); each input frame yields exactly one live frame (from push) and
// one smoothed frame, in order, the smoothed one lag_frames pushes later.
//
// Predictors: the causal relational fill (rigid motion of neighbouring markers) from the first
// frame; the subspace Kalman filter / fixed-lag smoother once a model exists (fitted from the
// warm-up frames, refitted on a frame-count schedule). A missing marker gets the
// inverse-variance fusion of the two, each variance measured on the data (pseudo-gaps for the
// relational fill by age, held-out frames for the subspace); the reported sd is the fused one.
// On the smoothed topic the relational fill also uses the frame where the gap closes when that
// is inside the window (forward and backward fills cross-faded). The subspace's variance in the
// fusion is also measured on the stream (StreamFusion: its disagreement with the relational
// fill and its error at the gaps that closed).
//
// Model changes: fits run through the RefitLauncher; the job filters the window of its
// snapshot and the frames pushed since (handed over in a FrameInbox) up to a few frames before
// its swap frame, and the filler catches up on the rest a few steps per push, so the swap itself
// is O(1). The output is a function of the frames and the schedule of snapshots and
// swaps (model_schedule()), which depends on frame counts only unless never_block postponed a
// swap (late_swaps()).
//
// Cost per push: the filter step O(m·d + d²) in a steady stretch, O(d³) when the set of
// observed markers changes; the smoother O(d³) (L > 2d) or O(L·d²); at most catch_up_steps more
// filter steps
// while a new model catches up; the relational predictor O(N²/stride + N) plus O(N) per
// missing marker (O(L) more per missing marker on the smoothed topic).
class StreamingFiller {
 public:
  StreamingFiller(Eigen::Index coordinate_count, StreamingOptions options,
                  RefitLauncher launcher = {});
  ~StreamingFiller();
  StreamingFiller(const StreamingFiller&) = delete;
  StreamingFiller& operator=(const StreamingFiller&) = delete;

  // Pushes frame `index = frames_pushed()`; returns its live output and appends the smoothed
  // frame that became final (if any) to `smoothed`.
  StreamFrame push(const Eigen::Ref<const Vector>& frame, std::vector<StreamFrame>& smoothed);

  // End of stream: waits for a pending fit, appends the remaining smoothed frames.
  void flush(std::vector<StreamFrame>& smoothed);

  [[nodiscard]] std::int64_t frames_pushed() const { return pushed_; }
  [[nodiscard]] const std::shared_ptr<const SubspaceModel>& model() const { return model_; }
  [[nodiscard]] const StreamingOptions& options() const { return options_; }
  [[nodiscard]] std::int64_t local_fill_frames() const { return local_fill_frames_; }
  [[nodiscard]] std::uint32_t refits() const {
    return model_versions_ > 0 ? model_versions_ - 1 : 0;
  }
  [[nodiscard]] double tolerance() const {
    return active_ ? active_->tolerance : options_.model.tol;
  }
  // Swaps postponed because their fit was not ready at the swap frame (never_block).
  [[nodiscard]] std::uint64_t late_swaps() const { return late_swaps_; }
  [[nodiscard]] const std::vector<ModelSpan>& model_schedule() const { return schedule_; }
  [[nodiscard]] const CausalRelational& relational() const { return relational_; }

 private:
  struct Pending {
    std::int64_t index = 0;
    SharedFrame frame;
    Vector forward;                   // D: causal forward fill of missing markers (NaN: none)
    std::vector<double> forward_var;  // N: its per-axis error variance
    std::vector<std::uint8_t> forward_predictors;  // N: PredictorBits of the forward fill
    std::vector<std::int32_t> age;  // N: frames since the marker's last observation (0: seen)
    bool local_fill = false;
    std::vector<ExemplarSample> exemplar;  // the causal exemplar's estimates of missing markers
  };

  void launch(std::int64_t index, bool first);
  void take_result(bool wait);
  void advance_shadow(std::int64_t index, bool all);
  void swap_in(std::int64_t index);
  void emit_oldest(std::vector<StreamFrame>& smoothed);
  void fuse(StreamFusion& fusion, const Vector& frame, const Vector& relational,
            const std::vector<double>& relational_var,
            const std::vector<std::uint8_t>& relational_predictors,
            const std::vector<ExemplarSample>& exemplar, bool trust_subspace,
            StreamFrame& out) const;
  // Blends the end offset of an exemplar gap that closed into its frames still pending.
  void correct_exemplar(const ExemplarGapClose& closed);
  StreamFrame unfilled_frame(std::int64_t index, const Vector& frame) const;
  [[nodiscard]] std::int64_t next_snapshot_frame() const;
  double residual_ratio(const Vector& frame, const std::vector<std::uint8_t>& mask,
                        const Vector& x) const;
  bool residual_test_failed(double ratio);

  Eigen::Index coordinate_count_;
  Eigen::Index marker_count_;
  StreamingOptions options_;
  RefitLauncher launcher_;
  std::int64_t pushed_ = 0;
  std::uint32_t model_versions_ = 0;
  std::shared_ptr<const SubspaceModel> model_;
  std::optional<ModelTrack> active_;
  std::optional<ModelTrack> shadow_;  // a new model catching up
  std::int64_t shadow_snapshot_ = 0;
  bool shadow_late_ = false;          // the shadow's fit missed its swap frame
  std::int64_t swap_not_before_ = 0;  // forced schedule: the recorded swap frame
  std::deque<std::pair<std::int64_t, SharedFrame>> backlog_;  // frames the new model has not seen
  std::deque<Pending> pending_;  // frames not yet on the smoothed output
  CausalRelational relational_;
  CausalExemplar exemplar_;
  std::vector<ExemplarGapClose> exemplar_closed_;  // scratch
  std::shared_ptr<GapCloseEvidence> gap_close_evidence_;
  StreamFusion live_fusion_;  // per topic: subspace / relational fusion with its evidence
  StreamFusion smoothed_fusion_;

  std::shared_ptr<TrainingStats> stats_;  // touched only by the running job
  std::vector<SharedFrame> unlearned_;    // frames since the last snapshot
  std::shared_ptr<RefitJob> job_;
  std::future<std::optional<SubspaceModel>> refit_;
  std::int64_t take_at_ = -1;  // frame index at which the job's result is needed
  bool job_late_ = false;
  std::int64_t next_refit_at_ = 0;
  std::int64_t next_first_fit_at_ = 0;
  std::size_t forced_next_ = 0;  // next span of options_.forced_schedule
  std::uint64_t late_swaps_ = 0;
  std::vector<ModelSpan> schedule_;

  std::int64_t local_fill_frames_ = 0;
  std::vector<double> ratio_history_;  // ring of recent ρ
  std::size_t ratio_next_ = 0;
};

}  // namespace markerfill::engine
