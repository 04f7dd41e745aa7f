#pragma once

#include <cstdint>
#include <deque>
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
};

// One output frame of the streaming filler (live or smoothed).
struct StreamFrame {
  std::int64_t index = 0;             // 0-based position of the input frame in the stream
  Vector positions;                   // D; NaN where there is no estimate
  std::vector<SampleState> states;    // N
  Vector sd;                          // N; 1σ of filled samples, NaN elsewhere
  bool warming_up = false;            // no model yet: passed through unfilled
  std::uint32_t model_version = 0;    // 0 = no model
};

// The streaming computation shared by markerfilld and `markerfill fill --lag`: learn the model
// from the first warmup_frames frames, then forward-filter every frame (live output, no added
// delay) and smooth with a fixed lag (smoothed output, lag_frames behind). Every input frame
// yields exactly one live frame (from push) and, eventually, one smoothed frame, in order.
class StreamingFiller {
 public:
  StreamingFiller(Eigen::Index coordinate_count, StreamingOptions options);

  // Pushes frame `index = frames_pushed()`; returns its live output and appends every smoothed
  // frame that became final to `smoothed` (a burst when the first model is fitted).
  StreamFrame push(const Eigen::Ref<const Vector>& frame, std::vector<StreamFrame>& smoothed);

  // End of stream: appends the remaining smoothed frames (smoothed with what is there).
  void flush(std::vector<StreamFrame>& smoothed);

  [[nodiscard]] std::int64_t frames_pushed() const { return pushed_; }
  [[nodiscard]] const std::shared_ptr<const SubspaceModel>& model() const { return model_; }
  [[nodiscard]] const StreamingOptions& options() const { return options_; }

 private:
  struct Pending {
    std::int64_t index;
    Vector frame;
    std::vector<std::uint8_t> mask;
    bool coasted;
  };

  void start_model(std::vector<StreamFrame>& smoothed);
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
};

}  // namespace markerfill::engine
