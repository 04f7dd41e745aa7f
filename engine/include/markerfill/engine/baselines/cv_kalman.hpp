#pragma once

#include <Eigen/Core>
#include <optional>

#include "markerfill/engine/types.hpp"

namespace markerfill::engine::baselines {

struct CvKalmanOptions {
  // Measurement noise variance r per coordinate, in (input length unit)^2. Must be > 0.
  double measurement_variance = 1e-3;
  // Spectral density q of the white acceleration noise, in (length unit)^2 / s^3, used for every
  // coordinate; values below 1e-9 r / dt^3 (including 0) are raised to that floor so that Q stays
  // positive definite. Empty: estimated per coordinate by estimate_acceleration_psd.
  std::optional<double> acceleration_psd;
  // Prior standard deviation of the velocity (length unit / s) at a marker's first observed
  // frame (prior mean 0; the position prior there is flat). Empty: 10 times the RMS velocity
  // of consecutive observed samples of that coordinate, plus sqrt(2 r) / dt so it is never 0.
  std::optional<double> initial_velocity_sd;
};

struct CvKalmanResult {
  FrameMatrix positions;  // frames × 3·markers
  // frames × markers: per-axis 1σ, sqrt(mean of the three smoothed position variances), for
  // every filled sample; NaN where observed or never observed.
  FrameMatrix sd;
};

// Estimate of the white-acceleration spectral density q of one coordinate (NaN = missing) from
// the mean square of second differences over triples of consecutive observed frames. For the
// constant-velocity model sampled at dt with measurement noise r,
//   E[(y_{k+1} - 2 y_k + y_{k-1})^2] = (2/3) q dt^3 + 6 r,
// so q = 3 (mean_square - 6 r) / (2 dt^3), floored at 1e-9 r / dt^3 to keep Q positive definite.
// Without any such triple the floor is returned. Preconditions: dt_s > 0, r > 0.
[[nodiscard]] double estimate_acceleration_psd(const Eigen::Ref<const Vector>& positions,
                                               double dt_s, double measurement_variance);

// Independent constant-velocity Kalman filter + Rauch–Tung–Striebel smoother per marker and axis,
// state [position, velocity], dt = 1 / rate_hz. A sample is observed when all three coordinates
// are finite. Interior gaps get the smoothed estimate; frames after the last observation get the
// filter's prediction and frames before the first observation the backward prediction (constant
// velocity extrapolation, variance growing as t^3). Observed samples are returned bit for bit;
// markers never observed stay NaN. When rate_hz or measurement_variance is not a positive finite
// number, nothing is estimated (missing samples NaN, sd all NaN).
[[nodiscard]] CvKalmanResult fill_cv_kalman(const FrameMatrix& frames, double rate_hz,
                                            const CvKalmanOptions& options = {});

}  // namespace markerfill::engine::baselines
