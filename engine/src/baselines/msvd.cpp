#include "markerfill/engine/baselines/msvd.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <vector>

#include "marker_samples.hpp"
#include "markerfill/engine/baselines/linear.hpp"

namespace markerfill::engine::baselines {
namespace {

struct MissingEntry {
  std::ptrdiff_t row;
  std::ptrdiff_t col;  // column of the active-only matrix
};

// Singular values (descending) and the matching right singular vectors (columns) of `centred`.
struct Spectrum {
  Vector singular_values;
  Matrix right_vectors;
};

Spectrum spectrum_of(const Matrix& centred) {
  Spectrum spectrum;
  if (centred.rows() >= 2 * centred.cols()) {
    // Tall matrix: the eigen-decomposition of the D×D Gram matrix costs O(T D^2 + D^3) instead of
    // the SVD's larger constant. Squaring loses accuracy only in singular values far below the
    // largest (relative error ~ eps * (s_max / s)^2), which neither rank rule depends on.
    Matrix gram = Matrix::Zero(centred.cols(), centred.cols());
    gram.selfadjointView<Eigen::Lower>().rankUpdate(centred.transpose());
    const Eigen::SelfAdjointEigenSolver<Matrix> solver(gram);  // reads the lower triangle only
    const std::ptrdiff_t count = centred.cols();
    spectrum.singular_values.resize(count);
    spectrum.right_vectors.resize(count, count);
    for (std::ptrdiff_t k = 0; k < count; ++k) {
      const std::ptrdiff_t source = count - 1 - k;  // eigenvalues come ascending
      spectrum.singular_values(k) = std::sqrt(std::max(solver.eigenvalues()(source), 0.0));
      spectrum.right_vectors.col(k) = solver.eigenvectors().col(source);
    }
  } else {
    const Eigen::BDCSVD<Matrix> svd(centred, Eigen::ComputeThinV);
    spectrum.singular_values = svd.singularValues();
    spectrum.right_vectors = svd.matrixV();
  }
  return spectrum;
}

std::ptrdiff_t choose_rank(const Vector& singular_values, const MsvdOptions& options) {
  const std::ptrdiff_t available = singular_values.size();
  if (options.fixed_rank) return std::clamp<std::ptrdiff_t>(*options.fixed_rank, 0, available);
  double total = 0.0;
  for (std::ptrdiff_t k = 0; k < available; ++k) total += singular_values(k);
  if (!(total > 0.0)) return 0;
  const double target = (1.0 - options.energy_tolerance) * total;
  double cumulative = 0.0;
  for (std::ptrdiff_t k = 0; k < available; ++k) {
    cumulative += singular_values(k);
    if (cumulative >= target) return k + 1;
  }
  return available;
}

}  // namespace

MsvdResult fill_msvd_detailed(const FrameMatrix& frames, const MsvdOptions& options) {
  MsvdResult result;
  result.positions = detail::observed_only(frames);
  const std::ptrdiff_t frame_count = frames.rows();
  const std::ptrdiff_t marker_count = frames.cols() / 3;

  std::vector<std::ptrdiff_t> active_markers;
  std::vector<std::vector<std::ptrdiff_t>> knots_of_active;
  for (std::ptrdiff_t marker = 0; marker < marker_count; ++marker) {
    std::vector<std::ptrdiff_t> knots = detail::observed_frames(frames, marker);
    if (knots.empty()) continue;
    active_markers.push_back(marker);
    knots_of_active.push_back(std::move(knots));
  }
  const auto active_count = static_cast<std::ptrdiff_t>(active_markers.size());
  const std::ptrdiff_t active_cols = 3 * active_count;

  // Initial guess: linear interpolation inside the observed span; outside it the nearest
  // observation (fill_linear already holds edges) or the column mean. Whatever the rank rule
  // keeps of the initial error is never corrected, so a poor edge guess is locked in when d
  // exceeds the true rank: on slowly varying data holding the edge is far closer than the mean.
  const FrameMatrix linear = fill_linear(frames);
  Matrix x(frame_count, active_cols);
  std::vector<MissingEntry> missing;
  for (std::ptrdiff_t a = 0; a < active_count; ++a) {
    const std::ptrdiff_t marker = active_markers[static_cast<std::size_t>(a)];
    const std::vector<std::ptrdiff_t>& knots = knots_of_active[static_cast<std::size_t>(a)];
    for (std::ptrdiff_t axis = 0; axis < 3; ++axis) {
      const std::ptrdiff_t source_col = 3 * marker + axis;
      const std::ptrdiff_t col = 3 * a + axis;
      double sum = 0.0;
      for (const std::ptrdiff_t frame : knots) sum += frames(frame, source_col);
      const double observed_mean = sum / static_cast<double>(knots.size());
      for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
        const bool edge = frame < knots.front() || frame > knots.back();
        x(frame, col) = (edge && options.edge_init == MsvdEdgeInit::column_mean)
                            ? observed_mean
                            : linear(frame, source_col);
      }
    }
    std::size_t next_knot = 0;
    for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
      if (next_knot < knots.size() && knots[next_knot] == frame) {
        ++next_knot;
        for (std::ptrdiff_t axis = 0; axis < 3; ++axis) {
          x(frame, 3 * a + axis) = frames(frame, 3 * marker + axis);
        }
        continue;
      }
      for (std::ptrdiff_t axis = 0; axis < 3; ++axis) missing.push_back({frame, 3 * a + axis});
    }
  }

  if (!missing.empty()) {
    const int max_iterations = std::max(options.max_iterations, 0);
    for (int iteration = 1; iteration <= max_iterations; ++iteration) {
      const Eigen::RowVectorXd mean = x.colwise().mean();
      const Matrix centred = x.rowwise() - mean;
      const Spectrum spectrum = spectrum_of(centred);
      const std::ptrdiff_t rank = choose_rank(spectrum.singular_values, options);
      const Matrix basis = spectrum.right_vectors.leftCols(rank);
      const Matrix scores = centred * basis;  // frames × rank

      double change_squared = 0.0;
      double size_squared = 0.0;
      for (const MissingEntry& entry : missing) {
        const double centred_estimate =
            rank > 0 ? scores.row(entry.row).dot(basis.row(entry.col)) : 0.0;
        const double estimate = mean(entry.col) + centred_estimate;
        const double change = estimate - x(entry.row, entry.col);
        change_squared += change * change;
        size_squared += centred_estimate * centred_estimate;
        x(entry.row, entry.col) = estimate;
      }

      result.iterations = iteration;
      result.rank = rank;
      if (size_squared > 0.0) {
        result.relative_change = std::sqrt(change_squared / size_squared);
      } else {
        result.relative_change =
            change_squared > 0.0 ? std::numeric_limits<double>::infinity() : 0.0;
      }
      if (result.relative_change < options.convergence_tolerance) {
        result.converged = true;
        break;
      }
    }
    for (const MissingEntry& entry : missing) {
      const std::ptrdiff_t marker = active_markers[static_cast<std::size_t>(entry.col / 3)];
      result.positions(entry.row, 3 * marker + entry.col % 3) = x(entry.row, entry.col);
    }
  } else {
    result.converged = true;
  }
  return result;
}

FrameMatrix fill_msvd(const FrameMatrix& frames, const MsvdOptions& options) {
  return fill_msvd_detailed(frames, options).positions;
}

}  // namespace markerfill::engine::baselines
