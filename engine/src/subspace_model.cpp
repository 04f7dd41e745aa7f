#include "markerfill/engine/subspace_model.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <algorithm>
#include <cmath>

#include "markerfill/engine/symmetric_eigen.hpp"

namespace markerfill::engine {
namespace {

std::vector<Eigen::Index> active_coordinates(const std::vector<std::uint8_t>& active_markers) {
  std::vector<Eigen::Index> rows;
  for (std::size_t k = 0; k < active_markers.size(); ++k) {
    if (active_markers[k] != 0) {
      for (Eigen::Index a = 0; a < 3; ++a) rows.push_back(3 * static_cast<Eigen::Index>(k) + a);
    }
  }
  return rows;
}

// Builds the model from a mean and covariance over the active coordinates.
// `diff_spread` is, per coordinate, the std (or variance) of frame-to-frame differences.
SubspaceModel build_model(const Vector& mean, const Matrix& covariance,
                          const std::vector<std::uint8_t>& active_markers,
                          const Vector& diff_spread, std::int64_t training_frames,
                          const ModelOptions& options, const char* source) {
  const Eigen::Index D = static_cast<Eigen::Index>(active_markers.size()) * 3;
  const std::vector<Eigen::Index> rows = active_coordinates(active_markers);
  const Eigen::Index A = static_cast<Eigen::Index>(rows.size());

  Matrix cov_active(A, A);
  for (Eigen::Index i = 0; i < A; ++i) {
    for (Eigen::Index j = 0; j < A; ++j) cov_active(i, j) = covariance(rows[i], rows[j]);
  }
  // Descending order; tiny negative eigenvalues from pairwise estimates are clipped. The rank
  // rule needs every eigenvalue, the model only the first d vectors.
  const SymmetricEigen eig(cov_active);
  const Vector lambda = eig.values().cwiseMax(0.0);

  SubspaceModel model;
  model.singular_values =
      (lambda * static_cast<double>(std::max<std::int64_t>(training_frames, 1))).cwiseSqrt();
  Eigen::Index d =
      options.rank ? *options.rank : rank_for_tolerance(model.singular_values, options.tol);
  if (options.max_rank > 0) d = std::min(d, options.max_rank);
  d = std::clamp<Eigen::Index>(d, 1, std::max<Eigen::Index>(A, 1));
  const Matrix vectors = eig.leading_vectors(d);

  model.mean = Vector::Zero(D);
  model.basis = Matrix::Zero(D, d);
  model.residual_variance = Vector::Zero(D);
  for (Eigen::Index i = 0; i < A; ++i) {
    model.mean(rows[i]) = mean(rows[i]);
    model.basis.row(rows[i]) = vectors.row(i).head(d);
  }
  model.component_variance = lambda.head(d).cwiseMax(1e-12);
  for (Eigen::Index i = 0; i < A; ++i) {
    const double explained =
        (vectors.row(i).head(d).array().square() * lambda.head(d).transpose().array()).sum();
    model.residual_variance(rows[i]) = std::max(0.0, cov_active(i, i) - explained);
  }
  Vector q = Vector::Zero(D);
  for (Eigen::Index i = 0; i < A; ++i) q(rows[i]) = diff_spread(rows[i]);
  model.Q = options.process_noise_scale * (model.basis.transpose() * q.asDiagonal() * model.basis);
  model.Q = (0.5 * (model.Q + model.Q.transpose())).eval();
  // A component with no frame-to-frame motion would freeze the filter; keep Q positive definite.
  const double floor = 1e-9 * std::max(1.0, model.Q.diagonal().maxCoeff());
  model.Q.diagonal().array() += floor;
  model.sigma_r = options.sigma_r;
  model.active_markers = active_markers;
  model.training_frames = training_frames;
  model.training_source = source;
  return model;
}

Vector diff_spread_from(const TrainingStats& stats, ProcessNoise mode) {
  const Vector& n = stats.diff_count();
  Vector spread = Vector::Zero(n.size());
  for (Eigen::Index i = 0; i < n.size(); ++i) {
    if (n(i) < 1.0) continue;
    const double mean = stats.diff_sum()(i) / n(i);
    // ddof = 0, as numpy's std in the reference code.
    const double var = std::max(0.0, stats.diff_square_sum()(i) / n(i) - mean * mean);
    spread(i) = mode == ProcessNoise::diff_std ? std::sqrt(var) : var;
  }
  return spread;
}

std::vector<std::uint8_t> active_from_counts(const Vector& counts, std::int64_t minimum) {
  const Eigen::Index N = counts.size() / 3;
  std::vector<std::uint8_t> active(static_cast<std::size_t>(N), 0);
  for (Eigen::Index k = 0; k < N; ++k) {
    const double c = counts.segment(3 * k, 3).minCoeff();
    active[static_cast<std::size_t>(k)] =
        c >= static_cast<double>(std::max<std::int64_t>(minimum, 1));
  }
  return active;
}

bool use_complete_frames(std::int64_t complete, std::int64_t total, const ModelOptions& options) {
  switch (options.training) {
    case TrainingFrames::complete_only:
      return true;
    case TrainingFrames::all_frames:
      return false;
    case TrainingFrames::automatic:
      return complete >= options.min_complete_frames &&
             static_cast<double>(complete) >=
                 options.min_complete_fraction * static_cast<double>(total);
  }
  return false;
}

// EM passes for large marker sets (A > SymmetricEigen::small_matrix active coordinates). Each
// pass fills the missing coordinates from the current model, then updates the basis by one
// block power step on the filled data with a Rayleigh–Ritz rotation, keeping the starting
// model's rank: O(T·A·d) per pass instead of an A × A eigen-decomposition. The projection
// uses the orthonormal basis: Σ over observed markers of BₖᵀBₖ = I − Σ over missing ones, so a
// frame costs O(A·d + missing·d² + d³). The model is built from the converged fill with the
// rank rule, as after the full passes.
SubspaceModel em_low_rank(Matrix filled,
                          const std::vector<std::pair<Eigen::Index, Eigen::Index>>& missing,
                          const std::vector<Eigen::Index>& rows,
                          const std::vector<std::uint8_t>& active, const Vector& spread,
                          const SubspaceModel& start, const ModelOptions& options) {
  const Eigen::Index T = filled.rows();
  const Eigen::Index A = filled.cols();
  const Eigen::Index D = static_cast<Eigen::Index>(active.size()) * 3;
  const Eigen::Index d = start.rank();
  Matrix basis(A, d);
  Vector mean(A);
  for (Eigen::Index i = 0; i < A; ++i) {
    basis.row(i) = start.basis.row(rows[i]);
    mean(i) = start.mean(rows[i]);
  }
  Vector component_variance = start.component_variance;
  double noise = std::max(start.sigma_r, start.residual_variance.mean());

  // Frames with missing markers: (frame, first entry in `missing`, entry count).
  struct Gap {
    Eigen::Index frame;
    std::size_t begin;
    std::size_t end;
  };
  std::vector<Gap> gaps;
  for (std::size_t m = 0; m < missing.size(); ++m) {
    if (gaps.empty() || gaps.back().frame != missing[m].first)
      gaps.push_back({missing[m].first, m, m});
    gaps.back().end = m + 1;
  }
  const auto G = static_cast<Eigen::Index>(gaps.size());
  Matrix centred_observed(G, A);
  Vector previous_values = Vector::Zero(static_cast<Eigen::Index>(missing.size()));
  Vector values(static_cast<Eigen::Index>(missing.size()));
  Matrix centred;
  for (int iteration = 0; iteration < options.em_iterations; ++iteration) {
    for (Eigen::Index g = 0; g < G; ++g) {
      const Gap& gap = gaps[static_cast<std::size_t>(g)];
      centred_observed.row(g) = filled.row(gap.frame) - mean.transpose();
      for (std::size_t m = gap.begin; m < gap.end; ++m)
        centred_observed(g, missing[m].second) = 0.0;
    }
    const Matrix rhs = centred_observed * basis;  // G × d
    for (Eigen::Index g = 0; g < G; ++g) {
      const Gap& gap = gaps[static_cast<std::size_t>(g)];
      Matrix gram = Matrix::Identity(d, d);
      for (std::size_t m = gap.begin; m < gap.end; m += 3) {  // a marker's 3 columns are adjacent
        const Eigen::Ref<const Matrix> b = basis.middleRows(missing[m].second, 3);
        gram.noalias() -= b.transpose() * b;
      }
      gram.diagonal() += noise * component_variance.cwiseInverse();
      const Vector x = gram.ldlt().solve(rhs.row(g).transpose());
      for (std::size_t m = gap.begin; m < gap.end; ++m) {
        const Eigen::Index i = missing[m].second;
        filled(gap.frame, i) = mean(i) + basis.row(i).dot(x);
        values(static_cast<Eigen::Index>(m)) = filled(gap.frame, i);
      }
    }
    const double change = (values - previous_values).norm() / std::max(1e-12, values.norm());
    previous_values = values;
    const Eigen::RowVectorXd mu = filled.colwise().mean();
    centred = filled.rowwise() - mu;
    if (change < options.em_tolerance || iteration + 1 == options.em_iterations) break;

    // Block power step and Rayleigh–Ritz on the covariance centredᵀ·centred / T.
    const Matrix power = centred.transpose() * (centred * basis);
    const Eigen::HouseholderQR<Matrix> qr(power);
    basis = qr.householderQ() * Matrix::Identity(A, d);
    const Matrix projected = centred * basis;
    Matrix small = projected.transpose() * projected / static_cast<double>(T);
    small = (0.5 * (small + small.transpose())).eval();
    const Eigen::SelfAdjointEigenSolver<Matrix> ritz(small);
    basis = basis * ritz.eigenvectors().rowwise().reverse();
    component_variance = ritz.eigenvalues().reverse().cwiseMax(1e-12);
    mean = mu.transpose();
    const Vector column_variance =
        centred.colwise().squaredNorm().transpose() / static_cast<double>(T);
    const Vector explained = basis.array().square().matrix() * component_variance;
    noise = std::max(options.sigma_r,
                     (column_variance - explained).cwiseMax(0.0).sum() / static_cast<double>(D));
  }
  const Matrix cov_active = (centred.transpose() * centred) / static_cast<double>(T);
  Matrix cov = Matrix::Zero(D, D);
  Vector full_mean = Vector::Zero(D);
  const Eigen::RowVectorXd mu = filled.colwise().mean();
  for (Eigen::Index i = 0; i < A; ++i) {
    full_mean(rows[i]) = mu(i);
    for (Eigen::Index j = 0; j < A; ++j) cov(rows[i], rows[j]) = cov_active(i, j);
  }
  return build_model(full_mean, cov, active, spread, T, options, "EM");
}

}  // namespace

Eigen::Index SubspaceModel::active_marker_count() const {
  return static_cast<Eigen::Index>(std::count(active_markers.begin(), active_markers.end(), 1));
}

Eigen::Index rank_for_tolerance(const Vector& singular_values_descending, double tol) {
  const double total = singular_values_descending.sum();
  if (!(total > 0.0)) return 1;
  double running = 0.0;
  for (Eigen::Index d = 0; d < singular_values_descending.size(); ++d) {
    running += singular_values_descending(d);
    if (running >= (1.0 - tol) * total) return d + 1;
  }
  return singular_values_descending.size();
}

std::optional<SubspaceModel> fit_subspace(const TrainingStats& stats, const ModelOptions& options) {
  const Eigen::Index D = stats.coordinate_count();
  const Matrix n = stats.pair_counts();
  const std::int64_t complete = stats.complete_frame_count();
  const Vector& shift = stats.shift();
  const Vector spread = diff_spread_from(stats, options.process_noise);

  if (use_complete_frames(complete, stats.frame_count(), options)) {
    if (complete < 2) return std::nullopt;
    const double c = static_cast<double>(complete);
    const Vector centred_mean = stats.complete_sum() / c;
    const Matrix cov = stats.complete_products() / c - centred_mean * centred_mean.transpose();
    const std::vector<std::uint8_t> active(static_cast<std::size_t>(D / 3), 1);
    const Vector mean = centred_mean + shift;
    return build_model(mean, cov, active, spread, complete, options, "complete frames");
  }

  const Vector counts = n.diagonal();
  const std::vector<std::uint8_t> active =
      active_from_counts(counts, options.min_marker_observations);
  if (std::none_of(active.begin(), active.end(), [](std::uint8_t a) { return a != 0; })) {
    return std::nullopt;
  }
  const Matrix s1 = stats.pair_sums();
  const Matrix s2 = stats.pair_products();
  Vector centred_mean = Vector::Zero(D);
  for (Eigen::Index i = 0; i < D; ++i) {
    if (counts(i) > 0) centred_mean(i) = s1(i, i) / counts(i);
  }
  Matrix cov = Matrix::Zero(D, D);
  for (Eigen::Index j = 0; j < D; ++j) {
    for (Eigen::Index i = 0; i < D; ++i) {
      if (n(i, j) < 1.0) continue;
      const double mi = centred_mean(i);
      const double mj = centred_mean(j);
      cov(i, j) = (s2(i, j) - mj * s1(i, j) - mi * s1(j, i) + n(i, j) * mi * mj) / n(i, j);
    }
  }
  cov = (0.5 * (cov + cov.transpose())).eval();
  Vector mean = centred_mean;
  for (Eigen::Index i = 0; i < D; ++i) mean(i) = counts(i) > 0 ? centred_mean(i) + shift(i) : 0.0;
  return build_model(mean, cov, active, spread, stats.frame_count(), options, "pairwise moments");
}

Vector project_observed(const SubspaceModel& model, const Eigen::Ref<const Vector>& frame) {
  const Eigen::Index d = model.rank();
  const Eigen::Index N = model.marker_count();
  Matrix gram = Matrix::Zero(d, d);
  Vector rhs = Vector::Zero(d);
  for (Eigen::Index k = 0; k < N; ++k) {
    if (model.active_markers[static_cast<std::size_t>(k)] == 0) continue;
    if (!(std::isfinite(frame(3 * k)) && std::isfinite(frame(3 * k + 1)) &&
          std::isfinite(frame(3 * k + 2)))) {
      continue;
    }
    const Eigen::Ref<const Matrix> rows = model.basis.middleRows(3 * k, 3);
    gram.noalias() += rows.transpose() * rows;
    rhs.noalias() += rows.transpose() * (frame.segment(3 * k, 3) - model.mean.segment(3 * k, 3));
  }
  // MAP estimate under probabilistic PCA: prior x ~ N(0, diag(component_variance)), noise
  // variance = the mean residual variance (or σ_R when the basis explains everything).
  const double noise = std::max(model.sigma_r, model.residual_variance.mean());
  gram.diagonal() += (noise * model.component_variance.cwiseInverse());
  return gram.ldlt().solve(rhs);
}

std::optional<SubspaceModel> fit_subspace(const FrameMatrix& frames, const ModelOptions& options) {
  const Eigen::Index T = frames.rows();
  const Eigen::Index D = frames.cols();
  const Eigen::Index N = D / 3;
  if (T == 0 || D == 0 || D % 3 != 0) return std::nullopt;

  TrainingStats stats(D);
  for (Eigen::Index t = 0; t < T; ++t) stats.add(frames.row(t).transpose());
  const std::vector<std::uint8_t> active =
      active_from_counts(stats.pair_counts().diagonal(), options.min_marker_observations);
  if (std::none_of(active.begin(), active.end(), [](std::uint8_t a) { return a != 0; })) {
    return std::nullopt;
  }
  const std::vector<Eigen::Index> rows = active_coordinates(active);
  const Eigen::Index A = static_cast<Eigen::Index>(rows.size());

  // Frames complete over the active markers (a marker never seen must not veto every frame).
  std::vector<Eigen::Index> complete_rows;
  for (Eigen::Index t = 0; t < T; ++t) {
    bool complete = true;
    for (Eigen::Index k = 0; k < N && complete; ++k) {
      if (active[static_cast<std::size_t>(k)] != 0) complete = marker_observed(frames, t, k);
    }
    if (complete) complete_rows.push_back(t);
  }
  const Vector spread = diff_spread_from(stats, options.process_noise);
  const std::int64_t complete = static_cast<std::int64_t>(complete_rows.size());

  if (use_complete_frames(complete, T, options)) {
    if (complete < 2) return std::nullopt;
    Matrix data(complete, A);
    for (Eigen::Index r = 0; r < complete; ++r) {
      for (Eigen::Index i = 0; i < A; ++i)
        data(r, i) = frames(complete_rows[static_cast<std::size_t>(r)], rows[i]);
    }
    const Eigen::RowVectorXd mu = data.colwise().mean();
    data.rowwise() -= mu;
    Matrix cov = Matrix::Zero(D, D);
    Vector mean = Vector::Zero(D);
    const Matrix cov_active = (data.transpose() * data) / static_cast<double>(complete);
    for (Eigen::Index i = 0; i < A; ++i) {
      mean(rows[i]) = mu(i);
      for (Eigen::Index j = 0; j < A; ++j) cov(rows[i], rows[j]) = cov_active(i, j);
    }
    return build_model(mean, cov, active, spread, complete, options, "complete frames");
  }

  ModelOptions pairwise_options = options;
  pairwise_options.training = TrainingFrames::all_frames;
  std::optional<SubspaceModel> model = fit_subspace(stats, pairwise_options);
  if (!model || options.em_iterations <= 0) return model;

  // EM refinement: fill every missing active coordinate from its frame's projection, refit.
  Matrix filled(T, A);
  std::vector<std::pair<Eigen::Index, Eigen::Index>> missing;  // (frame, active column)
  for (Eigen::Index t = 0; t < T; ++t) {
    for (Eigen::Index i = 0; i < A; ++i) {
      const Eigen::Index k = rows[i] / 3;
      if (marker_observed(frames, t, k)) {
        filled(t, i) = frames(t, rows[i]);
      } else {
        missing.emplace_back(t, i);
        filled(t, i) = std::nan("");
      }
    }
  }
  if (A > SymmetricEigen::small_matrix) {
    return em_low_rank(std::move(filled), missing, rows, active, spread, *model, options);
  }
  Vector previous_values = Vector::Zero(static_cast<Eigen::Index>(missing.size()));
  for (int iteration = 0; iteration < options.em_iterations; ++iteration) {
    Eigen::Index last_frame = -1;
    Vector estimate;
    for (std::size_t m = 0; m < missing.size(); ++m) {
      const auto [t, i] = missing[m];
      if (t != last_frame) {
        const Vector x = project_observed(*model, frames.row(t).transpose());
        estimate = model->mean + model->basis * x;
        last_frame = t;
      }
      filled(t, i) = estimate(rows[i]);
    }
    Vector values(static_cast<Eigen::Index>(missing.size()));
    for (std::size_t m = 0; m < missing.size(); ++m) {
      values(static_cast<Eigen::Index>(m)) = filled(missing[m].first, missing[m].second);
    }
    const double change = (values - previous_values).norm() / std::max(1e-12, values.norm());
    previous_values = values;

    const Eigen::RowVectorXd mu = filled.colwise().mean();
    const Matrix centred = filled.rowwise() - mu;
    const Matrix cov_active = (centred.transpose() * centred) / static_cast<double>(T);
    Matrix cov = Matrix::Zero(D, D);
    Vector mean = Vector::Zero(D);
    for (Eigen::Index i = 0; i < A; ++i) {
      mean(rows[i]) = mu(i);
      for (Eigen::Index j = 0; j < A; ++j) cov(rows[i], rows[j]) = cov_active(i, j);
    }
    model = build_model(mean, cov, active, spread, T, options, "EM");
    if (change < options.em_tolerance) break;
  }
  return model;
}

}  // namespace markerfill::engine
