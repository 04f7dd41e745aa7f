#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <vector>

#include "markerfill/engine/causal_relational.hpp"
#include "markerfill/engine/types.hpp"

namespace markerfill::engine {

struct CausalExemplarOptions {
  int frame_markers = 4;        // K: markers whose rigid motion defines the local frame
  int describing_markers = 10;  // M: markers whose local positions describe the pose
  int nearest_frames = 60;      // k nearest library frames per estimate
  double ridge = 1.0;           // λ of the local regression (ExemplarOptions::ridge)
  // Library frames at least this many frames before the gap.
  Eigen::Index exclusion_frames = 5;
  // The library holds every stride-th frame of the stream so far; when it is full the stride
  // doubles and every other frame is dropped, so it spans the whole session in bounded memory
  // (the frames themselves: library_frames × 3N doubles).
  Eigen::Index library_frames = 512;
  // A gap is served once its library (frames where the marker and its neighbours are seen) has
  // this many frames: earlier in a session the causal relational fill serves alone.
  Eigen::Index min_library_rows = 120;
  // ... and once the stream is this many frames old (stream_settings: 10 s): with a few seconds
  // of library the nearest poses are not near, and the fusion trusted them too much there
  // (docs/streaming.md, "Choices measured and rejected").
  Eigen::Index min_stream_frames = 1200;
  // Library rows (a rigid fit and M local positions each) prepared per pushed frame over all gaps,
  // and nearest-pose estimates per pushed frame: bounds the cost of a frame where many markers
  // go missing at once. A missing marker not estimated in a frame carries its last local
  // position, moved by that frame's rigid motion.
  Eigen::Index rows_per_push = 128;
  int estimates_per_push = 8;
  // A gap is estimated again once this many frames have passed since its last estimate (the
  // local position varies slowly; the rigid motion is applied at every frame). stream_settings:
  // about 80 estimates per second.
  Eigen::Index estimate_stride_frames = 1;
  // The offset of the estimate at the marker's last sighting is carried into the gap with weight
  // exp(−age / offset_decay_frames) (0: kept whole). stream_settings sets it to 2 s of frames.
  double offset_decay_frames = 240.0;
  // Gaps with a library at once (each holds about library_frames × (3M + 3) doubles).
  int max_gaps = 32;
};

// One sample of the causal exemplar estimate of a missing marker.
struct ExemplarSample {
  Eigen::Index marker = 0;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  double variance = 0.0;                                   // per-axis mm² (neighbours' spread)
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();  // local → global at this frame
};

// A gap that closed at frame `end` (the marker seen again) after starting at `start`: the
// offsets (local frame) of the estimate against the observations before and after it.
struct ExemplarGapClose {
  Eigen::Index marker = 0;
  std::int64_t start = 0;
  std::int64_t end = 0;
  Eigen::Vector3d before = Eigen::Vector3d::Zero();
  Eigen::Vector3d after = Eigen::Vector3d::Zero();
};

// The nearest-pose predictor (ExemplarPredictor) over the stream's own past. When marker j goes
// missing at frame a, its K most rigid neighbours seen then (by the relational fill's recent
// distance statistics) define a local frame, its M most rigid ones describe the pose; the
// library is the frames of the session so far (a bounded, evenly thinned set) where j and those
// markers are seen, up to a − exclusion. At each gap frame j's local position is estimated from
// the k nearest library frames by description (biweight ridge regression), offset by the
// estimate's error at frame a − 1, and mapped to global by that frame's rigid motion. When j is
// seen again, the offset there is reported (ExemplarGapClose) so that a consumer holding the
// gap's frames (the smoothed topic) can blend the two offsets as the offline predictor does.
// Deterministic: every choice depends on the frames and frame counts only.
class CausalExemplar {
 public:
  using FramePtr = CausalRelational::FramePtr;

  CausalExemplar(Eigen::Index marker_count, CausalExemplarOptions options = {});
  ~CausalExemplar();
  CausalExemplar(CausalExemplar&&) noexcept;
  CausalExemplar& operator=(CausalExemplar&&) noexcept;

  // Takes the next frame (after relational.observe of the same frame). Appends the estimates of
  // the missing markers it serves to `samples` and the gaps that closed to `closed`.
  void observe(const FramePtr& frame, const CausalRelational& relational,
               std::vector<ExemplarSample>& samples, std::vector<ExemplarGapClose>& closed);

  [[nodiscard]] Eigen::Index library_size() const {
    return static_cast<Eigen::Index>(library_.size());
  }
  [[nodiscard]] std::size_t open_gaps() const { return gaps_.size(); }

 private:
  struct GapState;
  void start_gap(Eigen::Index j, const Vector& frame, const CausalRelational& relational);
  void finish(GapState& gap, const CausalRelational& relational) const;

  Eigen::Index marker_count_;
  CausalExemplarOptions options_;
  std::int64_t frames_ = 0;
  Eigen::Index stride_ = 1;
  std::vector<std::pair<std::int64_t, FramePtr>> library_;  // ascending frame index
  std::map<Eigen::Index, std::unique_ptr<GapState>> gaps_;  // by marker
  std::vector<std::uint8_t> was_seen_;                      // per marker, in the last frame
};

}  // namespace markerfill::engine
