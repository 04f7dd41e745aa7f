#include "markerfill/engine/training_stats.hpp"

#include <cmath>

namespace markerfill::engine {

TrainingStats::TrainingStats(Eigen::Index coordinate_count, Eigen::Index block_frames)
    : coordinate_count_(coordinate_count),
      block_frames_(block_frames > 0 ? block_frames : 1),
      block_values_(Matrix::Zero(block_frames_, coordinate_count)),
      block_observed_(Matrix::Zero(block_frames_, coordinate_count / 3)),
      complete_block_(Matrix::Zero(block_frames_, coordinate_count)),
      pair_counts_(Matrix::Zero(coordinate_count / 3, coordinate_count / 3)),
      pair_sums_(Matrix::Zero(coordinate_count, coordinate_count / 3)),
      pair_products_(Matrix::Zero(coordinate_count, coordinate_count)),
      complete_sum_(Vector::Zero(coordinate_count)),
      complete_products_(Matrix::Zero(coordinate_count, coordinate_count)),
      shift_(Vector::Constant(coordinate_count, std::nan(""))),
      previous_frame_(Vector::Constant(coordinate_count, std::nan(""))),
      diff_count_(Vector::Zero(coordinate_count)),
      diff_sum_(Vector::Zero(coordinate_count)),
      diff_square_sum_(Vector::Zero(coordinate_count)) {}

void TrainingStats::add(const Eigen::Ref<const Vector>& frame) {
  const Eigen::Index marker_count = coordinate_count_ / 3;
  bool complete = true;
  for (Eigen::Index k = 0; k < marker_count; ++k) {
    const bool seen = std::isfinite(frame(3 * k)) && std::isfinite(frame(3 * k + 1)) &&
                      std::isfinite(frame(3 * k + 2));
    for (Eigen::Index a = 0; a < 3; ++a) {
      const Eigen::Index i = 3 * k + a;
      if (seen && !std::isfinite(shift_(i))) shift_(i) = frame(i);
      block_values_(block_rows_, i) = seen ? frame(i) - shift_(i) : 0.0;
      if (seen && has_previous_ && std::isfinite(previous_frame_(i))) {
        const double d = frame(i) - previous_frame_(i);
        diff_count_(i) += 1.0;
        diff_sum_(i) += d;
        diff_square_sum_(i) += d * d;
      }
      previous_frame_(i) = seen ? frame(i) : std::nan("");
    }
    block_observed_(block_rows_, k) = seen ? 1.0 : 0.0;
    complete = complete && seen;
  }
  has_previous_ = true;
  if (complete) {
    complete_block_.row(complete_rows_) = block_values_.row(block_rows_);
    ++complete_rows_;
    ++complete_count_;
  } else {
    ++block_rows_;
  }
  ++frame_count_;
  if (block_rows_ == block_frames_ || complete_rows_ == block_frames_) fold_block();
}

void TrainingStats::fold_block() const {
  if (block_rows_ > 0) {
    const Eigen::Ref<const Matrix> values = block_values_.topRows(block_rows_);
    const Eigen::Ref<const Matrix> observed = block_observed_.topRows(block_rows_);
    pair_counts_.noalias() += observed.transpose() * observed;
    pair_sums_.noalias() += values.transpose() * observed;
    pair_products_.selfadjointView<Eigen::Lower>().rankUpdate(values.transpose());
    pair_products_.triangularView<Eigen::StrictlyUpper>() = pair_products_.transpose();
    block_rows_ = 0;
  }
  if (complete_rows_ > 0) {
    const Eigen::Ref<const Matrix> rows = complete_block_.topRows(complete_rows_);
    complete_sum_ += rows.colwise().sum().transpose();
    complete_products_.selfadjointView<Eigen::Lower>().rankUpdate(rows.transpose());
    complete_products_.triangularView<Eigen::StrictlyUpper>() = complete_products_.transpose();
    complete_rows_ = 0;
  }
}

Matrix TrainingStats::pair_counts() const {
  fold_block();
  const Eigen::Index D = coordinate_count_;
  Matrix n(D, D);
  for (Eigen::Index j = 0; j < D; ++j) {
    for (Eigen::Index i = 0; i < D; ++i) n(i, j) = pair_counts_(i / 3, j / 3);
  }
  n.array() += static_cast<double>(complete_count_);
  return n;
}
Matrix TrainingStats::pair_sums() const {
  fold_block();
  const Eigen::Index D = coordinate_count_;
  Matrix s(D, D);
  for (Eigen::Index j = 0; j < D; ++j) s.col(j) = pair_sums_.col(j / 3) + complete_sum_;
  return s;
}
Matrix TrainingStats::pair_products() const {
  fold_block();
  return pair_products_ + complete_products_;
}
const Vector& TrainingStats::complete_sum() const {
  fold_block();
  return complete_sum_;
}
const Matrix& TrainingStats::complete_products() const {
  fold_block();
  return complete_products_;
}

}  // namespace markerfill::engine
