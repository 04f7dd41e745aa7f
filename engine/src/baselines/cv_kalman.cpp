#include "markerfill/engine/baselines/cv_kalman.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <vector>

#include "marker_samples.hpp"

namespace markerfill::engine::baselines {
namespace {

using Eigen::Matrix2d;
using Eigen::Vector2d;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

bool positive_finite(double value) {
  return std::isfinite(value) && value > 0.0;
}

// Smallest q used, so that Q stays positive definite and the smoother's (P-)^-1 well defined.
double acceleration_psd_floor(double dt_s, double measurement_variance) {
  return 1e-9 * measurement_variance / (dt_s * dt_s * dt_s);
}

// Discretised white-noise-acceleration model (Bar-Shalom, Li & Kirubarajan 2001, "Estimation
// with Applications to Tracking and Navigation", sec. 6.2.2):
//   F = [1 dt; 0 1],  Q = q [dt^3/3  dt^2/2; dt^2/2  dt].
// Run backwards in time (x_k | x_{k+1} under a flat prior on the initial state), the model has
// F^-1 = [1 -dt; 0 1] and F^-1 Q F^-T = q [dt^3/3  -dt^2/2; -dt^2/2  dt].
struct CvModel {
  Matrix2d transition;
  Matrix2d process_noise;
  Matrix2d backward_transition;
  Matrix2d backward_process_noise;

  CvModel(double dt_s, double q) {
    const double dt2 = dt_s * dt_s;
    const double dt3 = dt2 * dt_s;
    transition << 1.0, dt_s, 0.0, 1.0;
    process_noise << q * dt3 / 3.0, q * dt2 / 2.0, q * dt2 / 2.0, q * dt_s;
    backward_transition << 1.0, -dt_s, 0.0, 1.0;
    backward_process_noise << q * dt3 / 3.0, -q * dt2 / 2.0, -q * dt2 / 2.0, q * dt_s;
  }
};

Matrix2d symmetrised(const Matrix2d& m) {
  const Matrix2d result = 0.5 * (m + m.transpose());
  return result;
}

// Reusable per-coordinate storage, indexed by frame.
struct AxisWork {
  std::vector<Vector2d> filtered_mean;
  std::vector<Matrix2d> filtered_cov;
  std::vector<Vector2d> predicted_mean;  // prediction for frame k from frame k - 1
  std::vector<Matrix2d> predicted_cov;
  std::vector<double> position;           // smoothed / predicted position mean
  std::vector<double> position_variance;  // its variance

  explicit AxisWork(std::size_t frame_count)
      : filtered_mean(frame_count),
        filtered_cov(frame_count),
        predicted_mean(frame_count),
        predicted_cov(frame_count),
        position(frame_count),
        position_variance(frame_count) {}
};

// RMS velocity between consecutive observed samples, in length unit / s.
double rms_knot_velocity(const Vector& y, const std::vector<std::ptrdiff_t>& knots, double dt_s) {
  double sum_squared = 0.0;
  std::size_t count = 0;
  for (std::size_t i = 0; i + 1 < knots.size(); ++i) {
    const double elapsed_s = static_cast<double>(knots[i + 1] - knots[i]) * dt_s;
    const double velocity = (y(knots[i + 1]) - y(knots[i])) / elapsed_s;
    sum_squared += velocity * velocity;
    ++count;
  }
  return count > 0 ? std::sqrt(sum_squared / static_cast<double>(count)) : 0.0;
}

// Kalman filter + RTS smoother for one coordinate; y is indexed by frame and read at knots only.
// Filter (Kalman 1960; Bar-Shalom et al. 2001 ch. 5, scalar measurement H = [1 0]):
//   m- = F m,  P- = F P F^T + Q,  S = P-_00 + r,  K = P- H^T / S,
//   m = m- + K (y - m-_0),  P = P- - K S K^T.
// Smoother (Rauch, Tung & Striebel 1965; Särkkä 2013, "Bayesian Filtering and Smoothing",
// sec. 8.2):
//   G_k = P_k F^T (P-_{k+1})^-1,  ms_k = m_k + G_k (ms_{k+1} - m-_{k+1}),
//   Ps_k = P_k + G_k (Ps_{k+1} - P-_{k+1}) G_k^T  (evaluated in an equivalent stable form).
void smooth_axis(const Vector& y, const std::vector<bool>& observed,
                 const std::vector<std::ptrdiff_t>& knots, const CvModel& model, double r,
                 double initial_velocity_variance, AxisWork& work) {
  const auto first = static_cast<std::size_t>(knots.front());
  const auto last = static_cast<std::size_t>(knots.back());
  const auto frame_count = static_cast<std::size_t>(y.size());
  const Matrix2d& f = model.transition;

  // Posterior after the first measurement with a flat position prior and N(0, sv^2) velocity.
  work.filtered_mean[first] = Vector2d(y(knots.front()), 0.0);
  work.filtered_cov[first] = Eigen::Vector2d(r, initial_velocity_variance).asDiagonal();
  for (std::size_t k = first + 1; k <= last; ++k) {
    const Vector2d predicted_mean = f * work.filtered_mean[k - 1];
    const Matrix2d predicted_cov =
        symmetrised(f * work.filtered_cov[k - 1] * f.transpose() + model.process_noise);
    work.predicted_mean[k] = predicted_mean;
    work.predicted_cov[k] = predicted_cov;
    if (!observed[k]) {
      work.filtered_mean[k] = predicted_mean;
      work.filtered_cov[k] = predicted_cov;
      continue;
    }
    const double innovation_variance = predicted_cov(0, 0) + r;
    const Vector2d gain = predicted_cov.col(0) / innovation_variance;
    const double measured = y(static_cast<std::ptrdiff_t>(k));
    work.filtered_mean[k] = predicted_mean + gain * (measured - predicted_mean(0));
    // P - K S K^T written entrywise; the first row in the r / S form avoids cancellation.
    Matrix2d cov;
    cov(0, 0) = predicted_cov(0, 0) * r / innovation_variance;
    cov(0, 1) = predicted_cov(0, 1) * r / innovation_variance;
    cov(1, 0) = cov(0, 1);
    cov(1, 1) =
        predicted_cov(1, 1) - predicted_cov(0, 1) * predicted_cov(0, 1) / innovation_variance;
    work.filtered_cov[k] = cov;
  }

  Vector2d smoothed_mean = work.filtered_mean[last];
  Matrix2d smoothed_cov = work.filtered_cov[last];
  work.position[last] = smoothed_mean(0);
  work.position_variance[last] = smoothed_cov(0, 0);
  Vector2d first_mean = smoothed_mean;
  Matrix2d first_cov = smoothed_cov;
  for (std::size_t k = last; k-- > first;) {
    const Matrix2d smoother_gain =
        work.filtered_cov[k] * f.transpose() * work.predicted_cov[k + 1].inverse();
    smoothed_mean =
        work.filtered_mean[k] + smoother_gain * (smoothed_mean - work.predicted_mean[k + 1]);
    // Ps_k = P_k + G (Ps_{k+1} - P-_{k+1}) G^T rewritten as a sum of PSD terms,
    //   (I - G F) P_k (I - G F)^T + G (Q + Ps_{k+1}) G^T,
    // (expand and use G P-_{k+1} G^T = P_k F^T G^T). The difference form cancels P_k against
    // G P- G^T, which at a marker's first frame (huge prior velocity variance, near-singular P-)
    // loses every significant digit; this form only loses what the small I - G F carries.
    const Matrix2d residual = Matrix2d::Identity() - smoother_gain * f;
    smoothed_cov = symmetrised(residual * work.filtered_cov[k] * residual.transpose() +
                               smoother_gain * (model.process_noise + smoothed_cov) *
                                   smoother_gain.transpose());
    work.position[k] = smoothed_mean(0);
    work.position_variance[k] = smoothed_cov(0, 0);
    first_mean = smoothed_mean;
    first_cov = smoothed_cov;
  }

  // After the last observation the smoothed and filtered densities coincide: predict forward.
  Vector2d mean = work.filtered_mean[last];
  Matrix2d cov = work.filtered_cov[last];
  for (std::size_t k = last + 1; k < frame_count; ++k) {
    mean = f * mean;
    cov = symmetrised(f * cov * f.transpose() + model.process_noise);
    work.position[k] = mean(0);
    work.position_variance[k] = cov(0, 0);
  }
  // Before the first observation: backward prediction from the smoothed first state.
  mean = first_mean;
  cov = first_cov;
  for (std::size_t k = first; k-- > 0;) {
    mean = model.backward_transition * mean;
    cov = symmetrised(model.backward_transition * cov * model.backward_transition.transpose() +
                      model.backward_process_noise);
    work.position[k] = mean(0);
    work.position_variance[k] = cov(0, 0);
  }
}

}  // namespace

double estimate_acceleration_psd(const Eigen::Ref<const Vector>& positions, double dt_s,
                                 double measurement_variance) {
  const double dt3 = dt_s * dt_s * dt_s;
  const double floor = acceleration_psd_floor(dt_s, measurement_variance);
  double sum_squared = 0.0;
  std::size_t count = 0;
  for (std::ptrdiff_t k = 1; k + 1 < positions.size(); ++k) {
    const double before = positions(k - 1);
    const double here = positions(k);
    const double after = positions(k + 1);
    if (!std::isfinite(before) || !std::isfinite(here) || !std::isfinite(after)) continue;
    const double second_difference = after - 2.0 * here + before;
    sum_squared += second_difference * second_difference;
    ++count;
  }
  if (count == 0) return floor;
  const double mean_square = sum_squared / static_cast<double>(count);
  const double q = 1.5 * (mean_square - 6.0 * measurement_variance) / dt3;
  return q > floor ? q : floor;
}

CvKalmanResult fill_cv_kalman(const FrameMatrix& frames, double rate_hz,
                              const CvKalmanOptions& options) {
  CvKalmanResult result;
  result.positions = detail::observed_only(frames);
  const std::ptrdiff_t frame_count = frames.rows();
  const std::ptrdiff_t marker_count = frames.cols() / 3;
  result.sd = FrameMatrix::Constant(frame_count, marker_count, kNaN);

  const double r = options.measurement_variance;
  const bool valid =
      positive_finite(rate_hz) && positive_finite(r) &&
      (!options.acceleration_psd ||
       (std::isfinite(*options.acceleration_psd) && *options.acceleration_psd >= 0.0)) &&
      (!options.initial_velocity_sd || positive_finite(*options.initial_velocity_sd));
  if (!valid) return result;
  const double dt_s = 1.0 / rate_hz;

  const auto frame_total = static_cast<std::size_t>(frame_count);
  AxisWork work(frame_total);
  Vector y(frame_count);  // one coordinate, NaN where the marker is not observed
  std::vector<bool> observed(frame_total);
  std::vector<double> variance_sum(frame_total);  // sum over the 3 axes, per frame

  for (std::ptrdiff_t marker = 0; marker < marker_count; ++marker) {
    const std::vector<std::ptrdiff_t> knots = detail::observed_frames(frames, marker);
    if (knots.empty()) continue;
    if (knots.size() == frame_total) continue;  // nothing to fill
    std::fill(observed.begin(), observed.end(), false);
    for (const std::ptrdiff_t frame : knots) observed[static_cast<std::size_t>(frame)] = true;
    std::fill(variance_sum.begin(), variance_sum.end(), 0.0);

    for (std::ptrdiff_t axis = 0; axis < 3; ++axis) {
      const std::ptrdiff_t col = 3 * marker + axis;
      for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
        y(frame) = observed[static_cast<std::size_t>(frame)] ? frames(frame, col) : kNaN;
      }
      const double q = options.acceleration_psd
                           ? std::max(*options.acceleration_psd, acceleration_psd_floor(dt_s, r))
                           : estimate_acceleration_psd(y, dt_s, r);
      const double velocity_sd =
          options.initial_velocity_sd
              ? *options.initial_velocity_sd
              : 10.0 * rms_knot_velocity(y, knots, dt_s) + std::sqrt(2.0 * r) / dt_s;
      const CvModel model(dt_s, q);
      smooth_axis(y, observed, knots, model, r, velocity_sd * velocity_sd, work);

      for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
        const auto index = static_cast<std::size_t>(frame);
        if (observed[index]) continue;
        result.positions(frame, col) = work.position[index];
        variance_sum[index] += work.position_variance[index];
      }
    }
    for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
      if (!observed[static_cast<std::size_t>(frame)]) {
        result.sd(frame, marker) = std::sqrt(variance_sum[static_cast<std::size_t>(frame)] / 3.0);
      }
    }
  }
  return result;
}

}  // namespace markerfill::engine::baselines
