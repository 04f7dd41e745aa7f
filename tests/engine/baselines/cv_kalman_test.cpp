#include "markerfill/engine/baselines/cv_kalman.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "baseline_test_support.hpp"

namespace markerfill::engine::baselines {
namespace {

using testing::kNaN;

// Simulates the white-noise-acceleration model exactly (x_{k+1} = F x_k + w, w ~ N(0, Q)) for
// every coordinate, with initial velocity ~ N(0, velocity_sd^2) and measurement noise N(0, r).
// Returns (truth positions, noisy measurements of every sample).
struct Simulated {
  FrameMatrix truth;
  FrameMatrix measured;
};

Simulated simulate_cv(std::mt19937_64& rng, std::ptrdiff_t frame_count, std::ptrdiff_t marker_count,
                      double rate_hz, double q, double r, double velocity_sd) {
  const double dt = 1.0 / rate_hz;
  Eigen::Matrix2d process_noise;
  process_noise << q * dt * dt * dt / 3.0, q * dt * dt / 2.0, q * dt * dt / 2.0, q * dt;
  const Eigen::Matrix2d noise_factor = process_noise.llt().matrixL();
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> start(-1000.0, 1000.0);
  Simulated sim{FrameMatrix(frame_count, 3 * marker_count),
                FrameMatrix(frame_count, 3 * marker_count)};
  for (std::ptrdiff_t col = 0; col < 3 * marker_count; ++col) {
    double position = start(rng);
    double velocity = velocity_sd * normal(rng);
    for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
      sim.truth(frame, col) = position;
      sim.measured(frame, col) = position + std::sqrt(r) * normal(rng);
      const Eigen::Vector2d w = noise_factor * Eigen::Vector2d(normal(rng), normal(rng));
      position += dt * velocity + w(0);
      velocity += w(1);
    }
  }
  return sim;
}

TEST(EstimateAccelerationPsd, HandCheckedConstantAcceleration) {
  // p = a t^2 / 2 with a = 1000 mm/s^2 at 100 Hz: every second difference is a dt^2 = 0.1 mm, so
  // q = 1.5 (0.01 - 6 r) / dt^3 = 1.5 * 0.004 / 1e-6 = 6000 mm^2/s^3 for r = 1e-3 mm^2.
  const double dt = 0.01;
  Vector positions(50);
  for (std::ptrdiff_t k = 0; k < positions.size(); ++k) {
    const double t = static_cast<double>(k) * dt;
    positions(k) = 0.5 * 1000.0 * t * t;
  }
  positions(10) = kNaN;  // removes three triples, changes nothing else
  EXPECT_NEAR(estimate_acceleration_psd(positions, dt, 1e-3), 6000.0, 1e-6);
  // A straight line has zero second differences: the floor 1e-9 r / dt^3.
  for (std::ptrdiff_t k = 0; k < positions.size(); ++k) positions(k) = 3.0 * static_cast<double>(k);
  EXPECT_DOUBLE_EQ(estimate_acceleration_psd(positions, dt, 1e-3), 1e-9 * 1e-3 / 1e-6);
  // No triple of consecutive observations: the floor as well.
  Vector sparse = Vector::Constant(9, kNaN);
  sparse(0) = 1.0;
  sparse(2) = 5.0;
  sparse(4) = 0.0;
  EXPECT_DOUBLE_EQ(estimate_acceleration_psd(sparse, dt, 1e-3), 1e-9 * 1e-3 / 1e-6);
}

TEST(EstimateAccelerationPsd, RecoversSimulatedSpectralDensity) {
  for (std::uint64_t seed = 0; seed < 4; ++seed) {
    std::mt19937_64 rng(seed + 77);
    const double q = 2000.0;
    const double r = 1e-4;
    const Simulated sim = simulate_cv(rng, 20000, 1, 100.0, q, r, 100.0);
    for (std::ptrdiff_t axis = 0; axis < 3; ++axis) {
      const Vector column = sim.measured.col(axis);
      EXPECT_NEAR(estimate_acceleration_psd(column, 0.01, r), q, 0.1 * q) << "seed=" << seed;
    }
  }
}

// Constant-velocity tracks (no acceleration at all) with measurement noise N(0, r), gaps of up to
// 40 frames. Two settings:
//  - default options (q estimated): errors are Gaussian with the reported sd when the model is
//    adequate, so every filled sample must be within 5 reported sigma (P(|z| > 5) = 6e-7);
//  - q = 0, the true model: the smoother is the least-squares line through all observations, so
//    inside the observed span the posterior sd is at most the measurement sigma and every
//    interior error is within 5 sqrt(r) = 0.16 mm. Edge gaps extrapolate and only get the sigma
//    bound.
TEST(FillCvKalman, ConstantVelocityTrackWithNoiseFilledWithinBound) {
  const double rate_hz = 100.0;
  const double r = 1e-3;
  CvKalmanOptions true_model;
  true_model.acceleration_psd = 0.0;
  for (std::uint64_t seed = 0; seed < 10; ++seed) {
    std::mt19937_64 rng(seed + 500);
    const std::ptrdiff_t frame_count = 800;
    const std::ptrdiff_t marker_count = 4;
    std::normal_distribution<double> normal(0.0, 1.0);
    std::uniform_real_distribution<double> velocity(-800.0, 800.0);
    FrameMatrix truth(frame_count, 3 * marker_count);
    FrameMatrix measured(frame_count, 3 * marker_count);
    for (std::ptrdiff_t col = 0; col < truth.cols(); ++col) {
      const double v = velocity(rng);
      const double p0 = 100.0 * normal(rng);
      for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
        truth(frame, col) = p0 + v * static_cast<double>(frame) / rate_hz;
        measured(frame, col) = truth(frame, col) + std::sqrt(r) * normal(rng);
      }
    }
    const testing::ObservationMask mask =
        testing::random_gaps(rng, frame_count, marker_count, 0.02, 40, 10);
    const FrameMatrix input = testing::apply_mask(measured, mask);
    std::vector<std::ptrdiff_t> first(static_cast<std::size_t>(marker_count), frame_count);
    std::vector<std::ptrdiff_t> last(static_cast<std::size_t>(marker_count), -1);
    for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
      for (std::ptrdiff_t marker = 0; marker < marker_count; ++marker) {
        if (!mask.at(frame, marker)) continue;
        const auto m = static_cast<std::size_t>(marker);
        first[m] = std::min(first[m], frame);
        last[m] = frame;
      }
    }

    for (const bool use_true_model : {false, true}) {
      const CvKalmanResult result = use_true_model ? fill_cv_kalman(input, rate_hz, true_model)
                                                   : fill_cv_kalman(input, rate_hz);
      testing::expect_observed_passthrough(input, result.positions);
      for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
        for (std::ptrdiff_t marker = 0; marker < marker_count; ++marker) {
          if (mask.at(frame, marker)) {
            ASSERT_TRUE(std::isnan(result.sd(frame, marker)));
            continue;
          }
          const double sd = result.sd(frame, marker);
          ASSERT_TRUE(std::isfinite(sd) && sd > 0.0);
          const auto m = static_cast<std::size_t>(marker);
          const bool interior = frame > first[m] && frame < last[m];
          if (use_true_model && interior) {
            ASSERT_LE(sd, std::sqrt(r)) << "seed=" << seed << " frame=" << frame;
          }
          for (std::ptrdiff_t axis = 0; axis < 3; ++axis) {
            const std::ptrdiff_t col = 3 * marker + axis;
            const double error = std::abs(result.positions(frame, col) - truth(frame, col));
            ASSERT_LE(error, 5.0 * sd) << "seed=" << seed << " frame=" << frame << " col=" << col
                                       << " true_model=" << use_true_model;
            if (use_true_model && interior) {
              ASSERT_LE(error, 5.0 * std::sqrt(r)) << "seed=" << seed << " frame=" << frame;
            }
          }
        }
      }
    }
  }
}

// With the true q, r and velocity prior the smoother's posterior is exact, so errors divided by
// the reported sd are N(0, 1): their mean square over many gaps must be close to 1.
TEST(FillCvKalman, ReportedSigmaIsCalibratedWhenTheModelIsTrue) {
  const double rate_hz = 120.0;
  const double q = 5e4;
  const double r = 0.25;
  const double velocity_sd = 300.0;
  CvKalmanOptions options;
  options.acceleration_psd = q;
  options.measurement_variance = r;
  options.initial_velocity_sd = velocity_sd;
  double sum_squared = 0.0;
  std::size_t count = 0;
  for (std::uint64_t seed = 0; seed < 30; ++seed) {
    std::mt19937_64 rng(seed + 900);
    const std::ptrdiff_t frame_count = 600;
    const std::ptrdiff_t marker_count = 3;
    const Simulated sim = simulate_cv(rng, frame_count, marker_count, rate_hz, q, r, velocity_sd);
    testing::ObservationMask mask = testing::random_gaps(rng, frame_count, marker_count, 0.02, 30);
    for (std::ptrdiff_t marker = 0; marker < marker_count; ++marker) mask.set(0, marker, true);
    const CvKalmanResult result =
        fill_cv_kalman(testing::apply_mask(sim.measured, mask), rate_hz, options);
    for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
      for (std::ptrdiff_t marker = 0; marker < marker_count; ++marker) {
        if (mask.at(frame, marker)) continue;
        for (std::ptrdiff_t axis = 0; axis < 3; ++axis) {
          const std::ptrdiff_t col = 3 * marker + axis;
          const double z =
              (result.positions(frame, col) - sim.truth(frame, col)) / result.sd(frame, marker);
          sum_squared += z * z;
          ++count;
        }
      }
    }
  }
  ASSERT_GT(count, 5000u);
  const double mean_square = sum_squared / static_cast<double>(count);
  EXPECT_GT(mean_square, 0.75);
  EXPECT_LT(mean_square, 1.3);
}

// Between two well-observed stretches the smoothed variance rises to a single maximum in the
// middle of the gap and falls again (the CV model is time-reversible, so the profile is symmetric).
TEST(FillCvKalman, SmoothedVarianceInGapIsLargestMidGap) {
  const double rate_hz = 100.0;
  for (const double q : {10.0, 1e3, 1e5}) {
    for (std::ptrdiff_t gap = 2; gap <= 40; gap += 1) {
      const std::ptrdiff_t frame_count = 400;
      const std::ptrdiff_t start = 180;
      std::mt19937_64 rng(static_cast<std::uint64_t>(gap));
      const Simulated sim = simulate_cv(rng, frame_count, 1, rate_hz, q, 1e-3, 100.0);
      FrameMatrix input = sim.measured;
      input.block(start, 0, gap, 3).setConstant(kNaN);
      CvKalmanOptions options;
      options.acceleration_psd = q;
      const CvKalmanResult result = fill_cv_kalman(input, rate_hz, options);

      std::ptrdiff_t peak = start;
      for (std::ptrdiff_t frame = start; frame < start + gap; ++frame) {
        if (result.sd(frame, 0) > result.sd(peak, 0)) peak = frame;
      }
      const std::ptrdiff_t low_centre = start + (gap - 1) / 2;
      const std::ptrdiff_t high_centre = start + gap / 2;
      EXPECT_TRUE(peak == low_centre || peak == high_centre) << "q=" << q << " gap=" << gap;
      for (std::ptrdiff_t frame = start + 1; frame <= low_centre; ++frame) {
        EXPECT_GT(result.sd(frame, 0), result.sd(frame - 1, 0)) << "q=" << q << " gap=" << gap;
      }
      for (std::ptrdiff_t frame = high_centre + 1; frame < start + gap; ++frame) {
        EXPECT_LT(result.sd(frame, 0), result.sd(frame - 1, 0)) << "q=" << q << " gap=" << gap;
      }
      EXPECT_NEAR(result.sd(low_centre, 0), result.sd(high_centre, 0), 1e-6 * result.sd(peak, 0));
    }
  }
}

// Textbook reference: the smoothed densities are the marginals of the joint Gaussian posterior
// over all 2T states, built directly as an information (precision) matrix: dynamics factors
// N(x_{k+1}; F x_k, Q), the velocity prior N(0, sv^2) at the first observed frame (flat elsewhere)
// and measurement factors N(y_k; p_k, r). Solved densely.
struct BatchPosterior {
  Vector position_mean;
  Vector position_variance;
};

BatchPosterior batch_posterior(const std::vector<double>& y, const std::vector<bool>& observed,
                               double dt, double q, double r, double velocity_sd) {
  const auto frame_count = static_cast<std::ptrdiff_t>(y.size());
  Eigen::Matrix2d f;
  f << 1.0, dt, 0.0, 1.0;
  Eigen::Matrix2d process_noise;
  process_noise << q * dt * dt * dt / 3.0, q * dt * dt / 2.0, q * dt * dt / 2.0, q * dt;
  const Eigen::Matrix2d q_inv = process_noise.inverse();
  Matrix precision = Matrix::Zero(2 * frame_count, 2 * frame_count);
  Vector information = Vector::Zero(2 * frame_count);
  for (std::ptrdiff_t k = 0; k + 1 < frame_count; ++k) {
    precision.block<2, 2>(2 * k, 2 * k) += f.transpose() * q_inv * f;
    precision.block<2, 2>(2 * k, 2 * k + 2) -= f.transpose() * q_inv;
    precision.block<2, 2>(2 * k + 2, 2 * k) -= q_inv * f;
    precision.block<2, 2>(2 * k + 2, 2 * k + 2) += q_inv;
  }
  bool prior_placed = false;
  for (std::ptrdiff_t k = 0; k < frame_count; ++k) {
    if (!observed[static_cast<std::size_t>(k)]) continue;
    if (!prior_placed) {
      precision(2 * k + 1, 2 * k + 1) += 1.0 / (velocity_sd * velocity_sd);
      prior_placed = true;
    }
    precision(2 * k, 2 * k) += 1.0 / r;
    information(2 * k) += y[static_cast<std::size_t>(k)] / r;
  }
  const Matrix covariance =
      precision.ldlt().solve(Matrix::Identity(2 * frame_count, 2 * frame_count));
  const Vector mean = covariance * information;
  BatchPosterior posterior{Vector(frame_count), Vector(frame_count)};
  for (std::ptrdiff_t k = 0; k < frame_count; ++k) {
    posterior.position_mean(k) = mean(2 * k);
    posterior.position_variance(k) = covariance(2 * k, 2 * k);
  }
  return posterior;
}

struct BatchCase {
  double rate_hz;
  double q;
  double r;
  double velocity_sd;
};

// The second case (nearly deterministic motion, vague velocity prior) makes the predicted
// covariance after a marker's first frame near-singular; the textbook difference form of the RTS
// covariance update loses all digits there, which this comparison catches.
class CvKalmanBatchAgreement : public ::testing::TestWithParam<BatchCase> {};

TEST_P(CvKalmanBatchAgreement, AgreesWithDenseBatchPosteriorOnSmallProblem) {
  const auto [rate_hz, q, r, velocity_sd] = GetParam();
  const double dt = 1.0 / rate_hz;
  CvKalmanOptions options;
  options.acceleration_psd = q;
  options.measurement_variance = r;
  options.initial_velocity_sd = velocity_sd;

  for (std::uint64_t seed = 0; seed < 10; ++seed) {
    std::mt19937_64 rng(seed + 4242);
    const std::ptrdiff_t frame_count = 40;
    const std::ptrdiff_t marker_count = 2;
    const Simulated sim = simulate_cv(rng, frame_count, marker_count, rate_hz, q, r, velocity_sd);
    testing::ObservationMask mask(frame_count, marker_count);
    // Marker 0: leading, interior and trailing gaps. Marker 1: random gaps, >= 2 observations.
    for (const std::ptrdiff_t frame : {0, 1, 5, 6, 7, 10, 14, 15, 16, 17, 18, 19, 20, 38, 39}) {
      mask.set(frame, 0, false);
    }
    std::bernoulli_distribution drop(0.4);
    for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) mask.set(frame, 1, !drop(rng));
    mask.set(3, 1, true);
    mask.set(11, 1, true);
    const FrameMatrix input = testing::apply_mask(sim.measured, mask);
    const CvKalmanResult result = fill_cv_kalman(input, rate_hz, options);
    testing::expect_observed_passthrough(input, result.positions);

    for (std::ptrdiff_t marker = 0; marker < marker_count; ++marker) {
      std::vector<bool> observed(static_cast<std::size_t>(frame_count));
      for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
        observed[static_cast<std::size_t>(frame)] = mask.at(frame, marker);
      }
      Vector variance_sum = Vector::Zero(frame_count);
      for (std::ptrdiff_t axis = 0; axis < 3; ++axis) {
        const std::ptrdiff_t col = 3 * marker + axis;
        std::vector<double> y(static_cast<std::size_t>(frame_count));
        for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
          y[static_cast<std::size_t>(frame)] = sim.measured(frame, col);
        }
        const BatchPosterior reference = batch_posterior(y, observed, dt, q, r, velocity_sd);
        variance_sum += reference.position_variance;
        // Relative to the column's magnitude: the dense solve itself is only that accurate.
        const double tolerance = 1e-9 * (1.0 + sim.measured.col(col).cwiseAbs().maxCoeff());
        for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
          if (mask.at(frame, marker)) continue;
          EXPECT_NEAR(result.positions(frame, col), reference.position_mean(frame), tolerance)
              << "seed=" << seed << " frame=" << frame << " col=" << col;
        }
      }
      for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
        if (mask.at(frame, marker)) continue;
        const double expected_sd = std::sqrt(variance_sum(frame) / 3.0);
        EXPECT_NEAR(result.sd(frame, marker), expected_sd, 1e-7 * expected_sd)
            << "seed=" << seed << " frame=" << frame << " marker=" << marker;
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(ModelSettings, CvKalmanBatchAgreement,
                         ::testing::Values(BatchCase{20.0, 200.0, 0.05, 50.0},
                                           BatchCase{100.0, 1e-3, 1e-3, 3000.0},
                                           BatchCase{250.0, 1e6, 1e-2, 10.0}));

TEST(FillCvKalman, NeverObservedAndInvalidArguments) {
  FrameMatrix frames = FrameMatrix::Constant(6, 6, kNaN);
  for (std::ptrdiff_t frame = 0; frame < 6; frame += 2) {
    frames.row(frame).head(3) << static_cast<double>(frame), 1.0, -1.0;
  }
  frames(3, 4) = 7.0;
  const CvKalmanResult result = fill_cv_kalman(frames, 100.0);
  testing::expect_observed_passthrough(frames, result.positions);
  EXPECT_TRUE(testing::marker_all_nan(result.positions, 1));
  EXPECT_TRUE(result.sd.col(1).array().isNaN().all());
  EXPECT_TRUE(std::isfinite(result.sd(1, 0)));
  EXPECT_TRUE(std::isnan(result.sd(2, 0)));
  EXPECT_TRUE(std::isfinite(result.positions(5, 0)));  // trailing frame extrapolated

  CvKalmanOptions bad_noise;
  bad_noise.measurement_variance = 0.0;
  for (const CvKalmanResult& invalid : {fill_cv_kalman(frames, 0.0), fill_cv_kalman(frames, kNaN),
                                        fill_cv_kalman(frames, 100.0, bad_noise)}) {
    testing::expect_observed_passthrough(frames, invalid.positions);
    EXPECT_TRUE(testing::marker_all_nan(invalid.positions.middleRows(1, 1), 0));
    EXPECT_TRUE(invalid.sd.array().isNaN().all());
  }
}

}  // namespace
}  // namespace markerfill::engine::baselines
