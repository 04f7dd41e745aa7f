#include "markerfill/engine/gap_refinement.hpp"

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <iterator>
#include <limits>
#include <random>

#include "markerfill/engine/cubic_spline.hpp"

namespace markerfill::engine {
namespace {

std::vector<Eigen::Index> complete_rows(const FrameMatrix& frames,
                                        const std::vector<std::uint8_t>& active) {
  std::vector<Eigen::Index> rows;
  for (Eigen::Index t = 0; t < frames.rows(); ++t) {
    bool complete = true;
    for (std::size_t k = 0; k < active.size() && complete; ++k) {
      if (active[k] != 0) complete = marker_observed(frames, t, static_cast<Eigen::Index>(k));
    }
    if (complete) rows.push_back(t);
  }
  return rows;
}

// Least-squares value and slope (per frame) of the residual at `from`, walking `dir`.
bool boundary_fit(const FrameMatrix& frames, const FrameMatrix& estimate, Eigen::Index marker,
                  Eigen::Index from, int dir, int count, Eigen::Vector3d& value,
                  Eigen::Vector3d& slope) {
  double sx = 0, sxx = 0, n = 0;
  Eigen::Vector3d sy = Eigen::Vector3d::Zero();
  Eigen::Vector3d sxy = Eigen::Vector3d::Zero();
  for (Eigen::Index u = from; u >= 0 && u < frames.rows() && n < count; u += dir) {
    if (!marker_observed(frames, u, marker)) break;
    const Eigen::Vector3d r = frames.row(u).segment(3 * marker, 3).transpose() -
                              estimate.row(u).segment(3 * marker, 3).transpose();
    if (!r.allFinite()) break;
    const double x = static_cast<double>(u - from);
    sx += x;
    sxx += x * x;
    sy += r;
    sxy += x * r;
    n += 1;
  }
  if (n == 0) return false;
  const double den = n * sxx - sx * sx;
  slope = den > 0 ? Eigen::Vector3d((n * sxy - sx * sy) / den) : Eigen::Vector3d::Zero();
  value = (sy - slope * sx) / n;
  return true;
}

// RMS 3-D error of the spline on stretches of `gap` frames hidden where `marker` is observed,
// within [from, to) — near the real gap, since the spline's error depends on how fast the
// marker moves there.
double spline_error(const FrameMatrix& frames, Eigen::Index marker, Eigen::Index gap,
                    Eigen::Index from, Eigen::Index to, unsigned seed) {
  const Eigen::Index T = frames.rows();
  FrameMatrix series = frames.middleCols(3 * marker, 3);
  std::mt19937 rng(seed + 7919U * static_cast<unsigned>(marker) +
                   104729U * static_cast<unsigned>(gap));
  std::vector<std::pair<Eigen::Index, Eigen::Index>> hidden;  // [start, start + gap)
  FrameMatrix punched = series;
  const Eigen::Index lo = std::max<Eigen::Index>(1, from);
  const Eigen::Index hi = std::min<Eigen::Index>(T - gap - 1, to - gap);
  if (hi < lo) return std::nan("");
  std::uniform_int_distribution<Eigen::Index> pick(lo, hi);
  for (int attempt = 0; attempt < 64 && hidden.size() < 6; ++attempt) {
    const Eigen::Index s = pick(rng);
    bool ok = true;
    for (Eigen::Index u = s - 1; u <= s + gap && ok; ++u) ok = marker_observed(punched, u, 0);
    for (const auto& [a, b] : hidden) ok = ok && (s + gap + 2 < a || s > b + 2);
    if (!ok) continue;
    for (Eigen::Index u = s; u < s + gap; ++u) punched.row(u).setConstant(std::nan(""));
    hidden.emplace_back(s, s + gap);
  }
  if (hidden.empty()) return std::nan("");
  const FrameMatrix filled = fill_cubic_spline(punched);
  double sq = 0;
  double n = 0;
  for (const auto& [a, b] : hidden) {
    for (Eigen::Index u = a; u < b; ++u) {
      sq += (filled.row(u) - series.row(u)).squaredNorm();
      n += 1;
    }
  }
  return std::sqrt(sq / n);
}

}  // namespace

Eigen::Index rank_for_options(const Vector& singular_values, const ModelOptions& options) {
  Eigen::Index d = options.rank ? *options.rank : rank_for_tolerance(singular_values, options.tol);
  if (options.max_rank > 0) d = std::min(d, options.max_rank);
  return std::clamp<Eigen::Index>(d, 1, std::max<Eigen::Index>(singular_values.size(), 1));
}

SubspaceModel truncate_rank(const SubspaceModel& model, Eigen::Index rank) {
  const Eigen::Index full = model.rank();
  const Eigen::Index d = std::clamp<Eigen::Index>(rank, 1, full);
  if (d == full) return model;
  SubspaceModel out = model;
  out.basis = model.basis.leftCols(d);
  out.component_variance = model.component_variance.head(d);
  // Variance of the dropped components returns to the residual.
  for (Eigen::Index i = 0; i < model.basis.rows(); ++i) {
    out.residual_variance(i) += (model.basis.row(i).tail(full - d).array().square() *
                                 model.component_variance.tail(full - d).transpose().array())
                                    .sum();
  }
  // Q = Cᵀ diag(q) C restricted to the kept columns is Q's leading block; only the floor that
  // keeps it positive definite depends on the rank (1e-9 of the largest diagonal, as the fit).
  const double old_floor = 1e-9 * std::max(1.0, model.Q.diagonal().maxCoeff() / (1.0 + 1e-9));
  Matrix Q = model.Q.topLeftCorner(d, d);
  Q.diagonal().array() -= old_floor;
  const double floor = 1e-9 * std::max(1.0, Q.diagonal().maxCoeff());
  Q.diagonal().array() += floor;
  out.Q = Q;
  return out;
}

Vector leave_one_out_marker_error(const SubspaceModel& model, const FrameMatrix& frames,
                                  const std::vector<Eigen::Index>& frame_rows) {
  const Eigen::Index N = model.marker_count();
  const Eigen::Index F = static_cast<Eigen::Index>(frame_rows.size());
  Vector error = Vector::Constant(N, std::nan(""));
  if (F == 0) return error;
  const double noise = std::max(model.sigma_r, model.residual_variance.mean());
  Matrix gram = model.basis.transpose() * model.basis;
  gram.diagonal() += noise * model.component_variance.cwiseInverse();
  Matrix centred(model.coordinate_count(), F);
  for (Eigen::Index f = 0; f < F; ++f) {
    Vector y = frames.row(frame_rows[static_cast<std::size_t>(f)]).transpose() - model.mean;
    for (Eigen::Index i = 0; i < y.size(); ++i) {
      if (!std::isfinite(y(i))) y(i) = 0.0;
    }
    centred.col(f) = y;
  }
  const Matrix projected = model.basis.transpose() * centred;  // d × F
  // Marker k from the others: x = G_k⁻¹ (Cᵀy − C_kᵀy_k) with G_k = G − C_kᵀC_k (G = the ridge
  // gram above), predicted C_k x. By the Woodbury identity C_k G_k⁻¹ = (I − M_k)⁻¹ B_k with
  // B_k = C_k G⁻¹ and M_k = B_k C_kᵀ (3 × 3), so
  //   C_k x = (I − M_k)⁻¹ (B_k Cᵀy − M_k y_k):
  // one d × d factorisation for all markers instead of one per marker.
  const Eigen::LDLT<Matrix> solver(gram);
  const Matrix gram_inverse = solver.solve(Matrix::Identity(gram.rows(), gram.cols()));
  for (Eigen::Index k = 0; k < N; ++k) {
    if (model.active_markers[static_cast<std::size_t>(k)] == 0) continue;
    const Matrix Ck = model.basis.middleRows(3 * k, 3);
    const Matrix Bk = Ck * gram_inverse;  // 3 × d
    const Eigen::Matrix3d Mk = Bk * Ck.transpose();
    const Eigen::Matrix3d IMk = Eigen::Matrix3d::Identity() - Mk;
    Matrix rhs = Bk * projected;  // 3 × F
    rhs.noalias() -= Mk * centred.middleRows(3 * k, 3);
    const Matrix predicted = IMk.partialPivLu().solve(rhs);  // 3 × F, centred
    error(k) = std::sqrt((predicted - centred.middleRows(3 * k, 3)).squaredNorm() /
                         static_cast<double>(F));
  }
  return error;
}

namespace {

// Alternate blocks of `block` frames: even blocks train, odd blocks test.
FrameMatrix training_blocks(const FrameMatrix& frames, Eigen::Index block) {
  const Eigen::Index T = frames.rows();
  Eigen::Index count = 0;
  for (Eigen::Index t = 0; t < T; ++t) count += (t / block) % 2 == 0;
  FrameMatrix train(count, frames.cols());
  Eigen::Index r = 0;
  for (Eigen::Index t = 0; t < T; ++t) {
    if ((t / block) % 2 == 0) train.row(r++) = frames.row(t);
  }
  return train;
}

// Complete test-block frames of `model`, at most ~400, evenly spread.
std::vector<Eigen::Index> evaluation_rows(const FrameMatrix& frames, const SubspaceModel& model,
                                          Eigen::Index block) {
  std::vector<Eigen::Index> rows;
  for (Eigen::Index t : complete_rows(frames, model.active_markers)) {
    if ((t / block) % 2 == 1) rows.push_back(t);
  }
  if (rows.size() > 400) {
    std::vector<Eigen::Index> thinned;
    const double step = static_cast<double>(rows.size()) / 400.0;
    for (int i = 0; i < 400; ++i) thinned.push_back(rows[static_cast<std::size_t>(i * step)]);
    rows = std::move(thinned);
  }
  return rows;
}

bool enough_blocks(Eigen::Index T, Eigen::Index block) {
  Eigen::Index train = 0;
  Eigen::Index test = 0;
  for (Eigen::Index t = 0; t < T; ++t) ((t / block) % 2 == 0 ? train : test) += 1;
  return train >= 4 && test > 0;
}

}  // namespace

Vector held_out_marker_error(const FrameMatrix& frames, const ModelOptions& options,
                             Eigen::Index block_frames) {
  const Eigen::Index block = std::max<Eigen::Index>(1, block_frames);
  if (!enough_blocks(frames.rows(), block))
    return Vector::Constant(frames.cols() / 3, std::nan(""));
  const std::optional<SubspaceModel> model = fit_subspace(training_blocks(frames, block), options);
  if (!model) return Vector::Constant(frames.cols() / 3, std::nan(""));
  return leave_one_out_marker_error(*model, frames, evaluation_rows(frames, *model, block));
}

double select_tolerance(const FrameMatrix& frames, const ModelOptions& options,
                        const std::vector<double>& candidates, Eigen::Index block_frames,
                        Vector* best_error) {
  const Eigen::Index block = std::max<Eigen::Index>(1, block_frames);
  if (candidates.empty() || !enough_blocks(frames.rows(), block)) return options.tol;
  // One fit at the smallest tolerance (the largest rank); every candidate's model is its
  // leading components (truncate_rank), exactly the fit at that tolerance.
  ModelOptions widest = options;
  widest.tol = *std::min_element(candidates.begin(), candidates.end());
  widest.rank.reset();
  const std::optional<SubspaceModel> full = fit_subspace(training_blocks(frames, block), widest);
  if (!full) return options.tol;
  const std::vector<Eigen::Index> rows = evaluation_rows(frames, *full, block);
  double best_tol = options.tol;
  double best = std::numeric_limits<double>::infinity();
  std::vector<std::pair<Eigen::Index, Vector>> done;  // by rank: candidates may share one
  for (double tol : candidates) {
    ModelOptions o = widest;
    o.tol = tol;
    const Eigen::Index d = rank_for_options(full->singular_values, o);
    auto found =
        std::find_if(done.begin(), done.end(), [d](const auto& e) { return e.first == d; });
    if (found == done.end()) {
      done.emplace_back(d, leave_one_out_marker_error(truncate_rank(*full, d), frames, rows));
      found = std::prev(done.end());
    }
    const Vector& e = found->second;
    double sum = 0;
    int n = 0;
    for (Eigen::Index k = 0; k < e.size(); ++k) {
      if (std::isfinite(e(k))) {
        sum += e(k);
        ++n;
      }
    }
    if (n > 0 && sum / n < best) {
      best = sum / n;
      best_tol = tol;
      if (best_error != nullptr) *best_error = e;
    }
  }
  return best_tol;
}

void refine_gaps(const FrameMatrix& frames, const FrameMatrix& model_estimate,
                 const Vector& model_error, const std::vector<SampleState>& states,
                 const RefineOptions& options, FrameMatrix& positions, FrameMatrix* sd) {
  const Eigen::Index T = frames.rows();
  const Eigen::Index N = frames.cols() / 3;
  FrameMatrix spline;
  if (options.spline_blend) spline = fill_cubic_spline(frames);
  for (Eigen::Index k = 0; k < N; ++k) {
    Eigen::Index t = 0;
    while (t < T) {
      if (marker_observed(frames, t, k)) {
        ++t;
        continue;
      }
      const Eigen::Index s = t;
      while (t < T && !marker_observed(frames, t, k)) ++t;
      const SampleState state = states[static_cast<std::size_t>(s * N + k)];
      if (state != SampleState::filled && state != SampleState::coasted) continue;
      const Eigen::Index gap = t - s;
      double error_variance = std::isfinite(model_error(k)) ? model_error(k) * model_error(k) : 0.0;
      if (options.boundary_correction) {
        Eigen::Vector3d v0, s0, v1, s1;
        const bool h0 = s > 0 && boundary_fit(frames, model_estimate, k, s - 1, -1,
                                              options.boundary_frames, v0, s0);
        const bool h1 = t < T && boundary_fit(frames, model_estimate, k, t, +1,
                                              options.boundary_frames, v1, s1);
        if (h0 || h1) {
          if (!h0) v0 = v1;
          if (!h1) v1 = v0;
          if (!h0 || !h1) {
            s0.setZero();
            s1.setZero();
          }
          const double w = std::min(1.0, options.slope_damping_frames / static_cast<double>(gap));
          const double L = static_cast<double>(gap + 1);
          for (Eigen::Index u = s; u < t; ++u) {
            const double a = static_cast<double>(u - s + 1) / L;
            const double h00 = 2 * a * a * a - 3 * a * a + 1;
            const double h10 = a * a * a - 2 * a * a + a;
            const double h01 = -2 * a * a * a + 3 * a * a;
            const double h11 = a * a * a - a * a;
            const Eigen::Vector3d c = h00 * v0 + h01 * v1 + w * L * (h10 * s0 + h11 * s1);
            positions.row(u).segment<3>(3 * k) += c.transpose();
          }
        }
      }
      // Spline blending only for interior gaps, where the spline interpolates.
      if (options.spline_blend && gap <= options.max_spline_gap_frames && s > 0 && t < T &&
          std::isfinite(model_error(k))) {
        const double es = spline_error(frames, k, gap, s - 2 * gap - 1, t + 2 * gap + 1,
                                       options.seed + static_cast<unsigned>(s));
        if (std::isfinite(es)) {
          const double em = model_error(k);
          const double w_spline = em * em / std::max(1e-12, em * em + es * es);
          error_variance = em * em * es * es / std::max(1e-12, em * em + es * es);
          for (Eigen::Index u = s; u < t; ++u) {
            positions.row(u).segment(3 * k, 3) =
                w_spline * spline.row(u).segment(3 * k, 3) +
                (1.0 - w_spline) * positions.row(u).segment(3 * k, 3);
          }
        }
      }
      // The boundary correction removes part of the single-frame reconstruction error em;
      // half of em² per gap gave per-axis 1σ coverage near 68 % on the tennis serve.
      constexpr double error_scale = 0.5;
      if (sd != nullptr && error_variance > 0.0) {
        for (Eigen::Index u = s; u < t; ++u) {
          const double v = (*sd)(u, k);
          if (std::isfinite(v)) (*sd)(u, k) = std::sqrt(v * v + error_scale * error_variance / 3.0);
        }
      }
    }
  }
}

}  // namespace markerfill::engine
