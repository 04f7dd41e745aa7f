#pragma once

#include <cstdint>

#include "markerfill/engine/types.hpp"

namespace markerfill::engine {

// Incremental second-order statistics of marker frames, enough to fit the subspace model
// without keeping the frames (the daemon keeps learning for the whole session).
//
// Two sets are kept:
// - complete frames only (the published method: PCA of the frames where every modelled
//   coordinate is observed);
// - pairwise-complete moments over all frames: for every coordinate pair (i, j), the count of
//   frames where both are observed and the sums of y_i and y_i·y_j over those frames. This
//   gives a covariance estimate that uses partial frames too.
// Frames are staged in a block and folded in with matrix products (a block of B frames costs
// a few D×B·B×D products instead of B rank-one updates). Complete frames go only into the
// complete-frame sums (one product); the pairwise moments add them back when read, so a
// stream without gaps pays one D² product per frame, not three.
class TrainingStats {
 public:
  explicit TrainingStats(Eigen::Index coordinate_count, Eigen::Index block_frames = 64);

  // `frame` has coordinate_count() entries; a marker (3 consecutive coordinates) with any
  // non-finite coordinate counts as missing as a whole.
  void add(const Eigen::Ref<const Vector>& frame);

  [[nodiscard]] Eigen::Index coordinate_count() const { return coordinate_count_; }
  [[nodiscard]] std::int64_t frame_count() const { return frame_count_; }
  [[nodiscard]] std::int64_t complete_frame_count() const { return complete_count_; }

  // The accessors below fold in any staged frames first.
  // Moments are of y - shift(), where shift is the first observed value of each coordinate
  // (keeps the sums small so that variances do not cancel catastrophically in long sessions).
  [[nodiscard]] const Vector& shift() const { return shift_; }
  [[nodiscard]] Matrix pair_counts() const;    // n_ij
  [[nodiscard]] Matrix pair_sums() const;      // (i, j): Σ y_i over frames with i and j
  [[nodiscard]] Matrix pair_products() const;  // Σ y_i·y_j over those frames
  [[nodiscard]] const Vector& complete_sum() const;
  [[nodiscard]] const Matrix& complete_products() const;

  // Frame-to-frame differences of consecutive frames where the coordinate is observed in both.
  [[nodiscard]] const Vector& diff_count() const { return diff_count_; }
  [[nodiscard]] const Vector& diff_sum() const { return diff_sum_; }
  [[nodiscard]] const Vector& diff_square_sum() const { return diff_square_sum_; }

 private:
  void fold_block() const;

  Eigen::Index coordinate_count_;
  Eigen::Index block_frames_;
  std::int64_t frame_count_ = 0;
  std::int64_t complete_count_ = 0;

  mutable Matrix block_values_;    // B × D, zero where missing
  mutable Matrix block_observed_;  // B × N, 1 observed / 0 missing (a marker as a whole)
  mutable Matrix complete_block_;  // B × D complete frames
  mutable Eigen::Index block_rows_ = 0;
  mutable Eigen::Index complete_rows_ = 0;

  // Pairwise moments of the partial frames only. A marker is observed or missing as a whole,
  // so the counts are kept per marker pair (N × N) and the sums per (coordinate, marker)
  // (D × N); the accessors expand them to D × D.
  mutable Matrix pair_counts_;
  mutable Matrix pair_sums_;
  mutable Matrix pair_products_;
  mutable Vector complete_sum_;
  mutable Matrix complete_products_;

  Vector shift_;
  Vector previous_frame_;
  bool has_previous_ = false;
  Vector diff_count_;
  Vector diff_sum_;
  Vector diff_square_sum_;
};

}  // namespace markerfill::engine
