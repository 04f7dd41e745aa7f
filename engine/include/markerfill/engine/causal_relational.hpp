#pragma once

#include <cstdint>
#include <limits>
#include <memory>
#include <vector>

#include "markerfill/engine/types.hpp"

namespace markerfill::engine {

struct CausalRelationalOptions {
  int neighbours = 4;  // markers in the rigid fit (≥ 3: rotation and translation)
  int pseudo_gaps_per_frame = 2;
  // Also fuse the marker's own held position (measured per marker). Off: on the shared trials
  // it did not help a subject standing still and misled once the motion started
  // (docs/streaming.md, "Choices measured and rejected").
  bool hold = false;
  // The pairwise distance statistics are updated every stats_stride frames, with exponential
  // forgetting (weight `forgetting` per update, 1/n while fewer updates than 1/forgetting).
  Eigen::Index stats_stride = 4;
  double forgetting = 0.01;
  // Pseudo-gaps measure the prediction error at ages 1, 2, 4, … up to this many frames.
  Eigen::Index max_error_age = 256;
  double prior_error_variance = 25.0;  // per-axis mm², before any pseudo-gap was measured
  // The marker's reference position at a gap end is the mean of its positions in up to this
  // many sightings next to that end (within 2× as many frames), each carried to the end frame
  // by the neighbours' rigid motion: it averages out the marker noise and the neighbours' in the
  // reference frame (1: the end frame alone, the default: 8 made the early-session gaps of the
  // streaming accuracy harness worse, docs/streaming.md, "Choices measured and rejected").
  int anchor_frames = 1;
  // Frames after a sample that the caller may ask about (the smoothing lag): kept in the
  // history for the backward fill.
  Eigen::Index lookahead_frames = 0;
};

// Causal relational predictor (rigid-neighbour fill): a missing marker is carried from its last
// observed position by the rigid motion (weighted Kabsch, fit_rigid) of the markers that kept
// the most constant distance to it recently, observed both then and now; translation only with
// one or two such markers. It reads only the frames given to observe() so far.
//
// The error of its predictions is measured on the data: on every frame one observed marker is
// predicted from a frame `age` frames back as if it had been missing since (a pseudo-gap), and
// the per-axis squared error is averaged per age bucket. The reported variance is that mean
// times a calibration factor from the quantiles of the recent standardized pseudo-gap errors,
// so that about 68 % fall within 1σ and 95 % within 2σ (the mean squared error alone was too
// wide on some trials and too narrow on others).
//
// For the smoothed topic, estimate_backward() fills a sample from the next sighting of the
// marker when it is in the frames observed so far (at most lookahead_frames ahead), and
// blend_bidirectional() cross-fades the two.
//
// The marker's own held position is a second causal predictor (right for markers standing
// still), its error measured per marker from its own displacement over each age bucket.
//
// Cost per frame: O(N) for the pseudo-gaps, O(N²/stats_stride) for the distance statistics,
// and O(N) per marker predicted (neighbour choice; the rigid fit is O(neighbours)).
class CausalRelational {
 public:
  using FramePtr = std::shared_ptr<const Vector>;

  explicit CausalRelational(Eigen::Index marker_count, CausalRelationalOptions options = {});

  // Takes the next frame (index = frames observed so far).
  void observe(const FramePtr& frame);

  // Marker k in frame `to`, carried from its (observed) position in frame `from` by the
  // neighbours observed in both. False when no neighbour is.
  bool transfer(Eigen::Index k, const Vector& from, const Vector& to, Eigen::Vector3d& out) const;
  // The same for a point given in the coordinates of `from` (the marker's reference position).
  bool transfer_point(Eigen::Index k, const Vector& from, const Eigen::Vector3d& point,
                      const Vector& to, Eigen::Vector3d& out) const;
  // Reference position of marker k in frame `index` (where it is observed; still in the
  // history): the mean of its sightings next to it, direction -1 = earlier frames, +1 = later
  // ones (only frames observed so far), each carried to `index` (anchor_frames).
  [[nodiscard]] Eigen::Vector3d anchor(Eigen::Index k, std::int64_t index, int direction) const;
  // Frame `index` if it is still in the history (null otherwise).
  [[nodiscard]] const FramePtr& frame_at(std::int64_t index) const;

  // Backward fill for the smoothed topic: marker k in frame `index` (missing there) from the
  // first frame after it, among those observed so far, where it is seen. False when there is
  // none in the history or no neighbour. `age_frames` = frames between the two.
  bool estimate_backward(Eigen::Index k, std::int64_t index, Eigen::Vector3d& out, double& variance,
                         std::uint8_t& predictors, std::int64_t& age_frames) const;

  // Marker k in frame `now` (the frame observed last) from its last observation before it;
  // `age_frames` = how many frames back that was. False when it was never observed or no neighbour
  // is.
  bool predict(Eigen::Index k, const Vector& now, Eigen::Vector3d& out,
               std::int64_t& age_frames) const;
  // As estimate() from the marker's last observation; false when it was never observed.
  bool estimate_forward(Eigen::Index k, const Vector& now, Eigen::Vector3d& out, double& variance,
                        std::uint8_t& predictors, std::int64_t& age_frames) const;

  // Measured per-axis error variance (mm²) of a prediction made age_frames after the last
  // observation.
  [[nodiscard]] double error_variance(std::int64_t age_frames) const;
  // The same for marker k: its own pseudo-gaps, shrunk towards the pooled value while few.
  [[nodiscard]] double error_variance(Eigen::Index k, std::int64_t age_frames) const;

  // Measured per-axis error variance (mm²) of holding marker k at a position age_frames old
  // (the marker's own displacement over that age; small for a marker standing still).
  [[nodiscard]] double hold_error_variance(Eigen::Index k, std::int64_t age_frames) const;

  // Marker k in `to` from its observed position in `from`, age_frames apart: the rigid-motion
  // transfer and the held position, fused by their measured error variances. `variance` is
  // the fused per-axis error variance, `predictors` the PredictorBits used
  // (predictor_relational, predictor_local for the held position). False when neither exists.
  bool estimate(Eigen::Index k, const Vector& from, const Vector& to, std::int64_t age_frames,
                Eigen::Vector3d& out, double& variance, std::uint8_t& predictors) const;
  // The same from a reference position of k given in the coordinates of `from` (anchor()).
  bool estimate(Eigen::Index k, const Vector& from, const Eigen::Vector3d& reference,
                const Vector& to, std::int64_t age_frames, Eigen::Vector3d& out, double& variance,
                std::uint8_t& predictors) const;

  // Recent (exponentially weighted) variance of the distance between markers i and j, mm²;
  // infinity while they were never seen together.
  [[nodiscard]] double distance_variance(Eigen::Index i, Eigen::Index j) const {
    const std::size_t ij = pair(i, j);
    return distance_updates_[ij] > 0 ? distance_variance_[ij]
                                     : std::numeric_limits<double>::infinity();
  }
  [[nodiscard]] std::int64_t frames_observed() const { return frames_; }
  // Index of the last frame where marker k was observed (-1: never).
  [[nodiscard]] std::int64_t last_seen_index(Eigen::Index k) const {
    return last_seen_index_[static_cast<std::size_t>(k)];
  }
  // The most recent frames (up to max_error_age), oldest first.
  [[nodiscard]] std::vector<FramePtr> recent_frames() const;

 private:
  [[nodiscard]] std::size_t pair(Eigen::Index i, Eigen::Index j) const {
    return static_cast<std::size_t>(i * marker_count_ + j);
  }
  void update_distance_statistics(const Vector& frame);
  void measure_pseudo_gap(const Vector& frame);
  // Per-marker measured variance before the calibration factor.
  [[nodiscard]] double raw_error_variance(Eigen::Index k, std::int64_t age_frames) const;
  void record_standardized(const Eigen::Vector3d& error, double variance);

  Eigen::Index marker_count_;
  CausalRelationalOptions options_;
  std::int64_t frames_ = 0;
  // N × N, symmetric: exponentially weighted mean and variance of the distance (mm, mm²) and
  // the number of updates.
  std::vector<double> distance_mean_;
  std::vector<double> distance_variance_;
  std::vector<std::uint32_t> distance_updates_;
  std::vector<FramePtr> last_seen_;
  std::vector<std::int64_t> last_seen_index_;
  std::vector<FramePtr> history_;  // ring of the last max_error_age (+ lookahead) frames
  // Per marker: reference position at its last sighting (anchor(k, last_seen, -1)), computed
  // when its gap begins; anchor_index_ = the sighting it belongs to.
  std::vector<Eigen::Vector3d> anchor_;
  std::vector<std::int64_t> anchor_index_;
  std::vector<std::int64_t> ages_;  // pseudo-gap ages, ascending
  std::vector<double> age_error_;   // per-axis mean squared error per age bucket
  std::vector<std::uint32_t> age_samples_;
  std::vector<double> marker_error_;           // N × buckets
  std::vector<std::uint32_t> marker_samples_;  // N × buckets
  std::vector<double> hold_error_;             // N × buckets, per-axis mean squared displacement
  std::vector<std::uint32_t> hold_samples_;    // N × buckets
  // Calibration of the per-marker variance: per-axis |error| / σ of recent pseudo-gaps (ring),
  // and the variance factor c² chosen from their quantiles (heavy tails make the mean squared
  // error cover more than 68 % within 1σ).
  std::vector<double> standardized_;
  std::size_t standardized_next_ = 0;
  std::uint64_t standardized_updates_ = 0;
  double calibration_ = 1.0;
  std::size_t next_bucket_ = 0;
  Eigen::Index next_marker_ = 0;
};

// A sample inside a gap, forward_age frames after the marker's last sighting and backward_age
// frames before its next: the forward and backward fills cross-faded linearly over the gap
// (weight of the backward fill = forward_age / (forward_age + backward_age)), so the estimate
// meets the observations at both ends. `variance` is the cross-faded per-axis error variance.
void blend_bidirectional(const Eigen::Vector3d& forward, double forward_variance,
                         std::int64_t forward_age, const Eigen::Vector3d& backward,
                         double backward_variance, std::int64_t backward_age, Eigen::Vector3d& out,
                         double& variance);

}  // namespace markerfill::engine
