#include "markerfill/engine/cubic_spline.hpp"

#include <gtest/gtest.h>

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include "baselines/baseline_test_support.hpp"

namespace markerfill::engine {
namespace testing = baselines::testing;
namespace {

using testing::kNaN;

// One coordinate (x) of a single marker observed at `knots` with `values`; y = z = 0.
FrameMatrix single_axis(std::ptrdiff_t frame_count, const std::vector<std::ptrdiff_t>& knots,
                        const std::vector<double>& values) {
  FrameMatrix frames = FrameMatrix::Constant(frame_count, 3, kNaN);
  for (std::size_t i = 0; i < knots.size(); ++i) frames.row(knots[i]) << values[i], 0.0, 0.0;
  return frames;
}

TEST(FillCubicSpline, HandCheckedFourKnotsSymmetric) {
  // Four knots: not-a-knot is the interpolating cubic. The data are symmetric about t = 2, so the
  // cubic is the even parabola y = c - a (t - 2)^2 with c - a = 1, c - 4a = 0: y(2) = 4/3.
  const FrameMatrix filled = fill_cubic_spline(single_axis(5, {0, 1, 3, 4}, {0, 1, 1, 0}));
  EXPECT_NEAR(filled(2, 0), 4.0 / 3.0, 1e-14);
  EXPECT_DOUBLE_EQ(filled(2, 1), 0.0);
}

TEST(FillCubicSpline, HandCheckedFiveKnotsUniform) {
  // Knots t = 0, 2, 4, 6, 8 with y = 0, 0, 1, 0, 0. By symmetry M0 = M4, M1 = M3; not-a-knot gives
  // M0 = 2 M1 - M2; the C2 rows read 2 M0 + 8 M1 + 2 M2 = 3 and 4 M1 + 8 M2 = -6, so
  // M1 = 1/4, M2 = -7/8, M0 = 11/8. At an interval midpoint S = (yl + yr)/2 - (Ml + Mr) h^2/16:
  // S(1) = -(M0 + M1)/4 = -13/32, S(3) = 1/2 - (M1 + M2)/4 = 21/32.
  const FrameMatrix filled = fill_cubic_spline(single_axis(9, {0, 2, 4, 6, 8}, {0, 0, 1, 0, 0}));
  EXPECT_NEAR(filled(1, 0), -13.0 / 32.0, 1e-14);
  EXPECT_NEAR(filled(3, 0), 21.0 / 32.0, 1e-14);
  EXPECT_NEAR(filled(5, 0), 21.0 / 32.0, 1e-14);
  EXPECT_NEAR(filled(7, 0), -13.0 / 32.0, 1e-14);
}

TEST(FillCubicSpline, FewerThanFourKnotsFallBackToLowerOrder) {
  // Three knots: the parabola through (0,0), (2,4), (4,16) is t^2.
  const FrameMatrix parabola = fill_cubic_spline(single_axis(6, {0, 2, 4}, {0, 4, 16}));
  EXPECT_NEAR(parabola(1, 0), 1.0, 1e-14);
  EXPECT_NEAR(parabola(3, 0), 9.0, 1e-14);
  EXPECT_DOUBLE_EQ(parabola(5, 0), 16.0);  // trailing edge held
  // Two knots: straight line.
  const FrameMatrix line = fill_cubic_spline(single_axis(5, {1, 4}, {3, 9}));
  EXPECT_DOUBLE_EQ(line(0, 0), 3.0);
  EXPECT_NEAR(line(2, 0), 5.0, 1e-14);
  EXPECT_NEAR(line(3, 0), 7.0, 1e-14);
  // One knot: constant.
  const FrameMatrix constant = fill_cubic_spline(single_axis(3, {1}, {-2}));
  EXPECT_DOUBLE_EQ(constant(0, 0), -2.0);
  EXPECT_DOUBLE_EQ(constant(2, 0), -2.0);
}

// Not-a-knot reproduces cubics: any cubic satisfies every interpolation, continuity and
// not-a-knot condition, and the solution is unique.
TEST(FillCubicSpline, ReproducesCubicPolynomialsOnInteriorGaps) {
  for (const std::ptrdiff_t frame_count : {6, 20, 150, 800}) {
    for (std::uint64_t seed = 0; seed < 25; ++seed) {
      std::mt19937_64 rng(seed * 104729 + static_cast<std::uint64_t>(frame_count));
      std::uniform_real_distribution<double> coefficient(-500.0, 500.0);
      const std::ptrdiff_t marker_count = 4;
      FrameMatrix truth(frame_count, 3 * marker_count);
      for (std::ptrdiff_t col = 0; col < truth.cols(); ++col) {
        const double c0 = coefficient(rng);
        const double c1 = coefficient(rng);
        const double c2 = coefficient(rng);
        const double c3 = coefficient(rng);
        for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
          const double t = static_cast<double>(frame) / static_cast<double>(frame_count);
          truth(frame, col) = c0 + t * (c1 + t * (c2 + t * c3));
        }
      }
      const testing::ObservationMask mask =
          testing::random_gaps(rng, frame_count, marker_count, 0.15, 8, 4);
      const FrameMatrix input = testing::apply_mask(truth, mask);
      const FrameMatrix filled = fill_cubic_spline(input);
      testing::expect_observed_passthrough(input, filled);

      for (std::ptrdiff_t marker = 0; marker < marker_count; ++marker) {
        std::ptrdiff_t first = frame_count;
        std::ptrdiff_t last = -1;
        for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
          if (mask.at(frame, marker)) {
            first = std::min(first, frame);
            last = frame;
          }
        }
        for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
          for (std::ptrdiff_t axis = 0; axis < 3; ++axis) {
            const std::ptrdiff_t col = 3 * marker + axis;
            const double expected = frame < first  ? truth(first, col)
                                    : frame > last ? truth(last, col)
                                                   : truth(frame, col);
            ASSERT_NEAR(filled(frame, col), expected, 1e-8)
                << "T=" << frame_count << " seed=" << seed << " frame=" << frame;
          }
        }
      }
    }
  }
}

// Dense reference: the 4(n-1) piecewise coefficients s_i(t) = a + b u + c u^2 + d u^3,
// u = t - x_i, from interpolation, C1 / C2 continuity and d_0 = d_1, d_{n-3} = d_{n-2}.
std::vector<double> dense_not_a_knot(const std::vector<double>& x, const std::vector<double>& y,
                                     const std::vector<double>& at) {
  const auto n = static_cast<std::ptrdiff_t>(x.size());
  const std::ptrdiff_t unknowns = 4 * (n - 1);
  Matrix system = Matrix::Zero(unknowns, unknowns);
  Vector rhs = Vector::Zero(unknowns);
  std::ptrdiff_t row = 0;
  for (std::ptrdiff_t i = 0; i + 1 < n; ++i) {
    const double h = x[static_cast<std::size_t>(i + 1)] - x[static_cast<std::size_t>(i)];
    system(row, 4 * i) = 1.0;
    rhs(row++) = y[static_cast<std::size_t>(i)];
    system.block(row, 4 * i, 1, 4) << 1.0, h, h * h, h * h * h;
    rhs(row++) = y[static_cast<std::size_t>(i + 1)];
    if (i + 2 < n) {
      system.block(row, 4 * i, 1, 4) << 0.0, 1.0, 2.0 * h, 3.0 * h * h;
      system(row++, 4 * (i + 1) + 1) = -1.0;
      system.block(row, 4 * i, 1, 4) << 0.0, 0.0, 2.0, 6.0 * h;
      system(row++, 4 * (i + 1) + 2) = -2.0;
    }
  }
  system(row, 3) = 1.0;
  system(row++, 7) = -1.0;
  system(row, 4 * (n - 3) + 3) = 1.0;
  system(row++, 4 * (n - 2) + 3) = -1.0;
  EXPECT_EQ(row, unknowns);
  const Vector coefficients = system.partialPivLu().solve(rhs);

  std::vector<double> values;
  for (const double t : at) {
    std::ptrdiff_t i = 0;
    while (i + 2 < n && t > x[static_cast<std::size_t>(i + 1)]) ++i;
    const double u = t - x[static_cast<std::size_t>(i)];
    values.push_back(coefficients(4 * i) +
                     u * (coefficients(4 * i + 1) +
                          u * (coefficients(4 * i + 2) + u * coefficients(4 * i + 3))));
  }
  return values;
}

TEST(FillCubicSpline, AgreesWithDensePiecewiseSolveOnRandomData) {
  for (std::uint64_t seed = 0; seed < 60; ++seed) {
    std::mt19937_64 rng(seed);
    std::uniform_int_distribution<std::ptrdiff_t> step(1, 5);
    std::uniform_int_distribution<int> knot_count(4, 30);
    std::uniform_real_distribution<double> value(-10.0, 10.0);
    std::vector<std::ptrdiff_t> knots{0};
    const int n = knot_count(rng);
    while (static_cast<int>(knots.size()) < n) knots.push_back(knots.back() + step(rng));
    std::vector<double> x;
    std::vector<double> y;
    for (const std::ptrdiff_t k : knots) {
      x.push_back(static_cast<double>(k));
      y.push_back(value(rng));
    }
    std::vector<double> gap_frames;
    for (std::ptrdiff_t frame = 0; frame < knots.back(); ++frame) {
      if (!std::binary_search(knots.begin(), knots.end(), frame)) {
        gap_frames.push_back(static_cast<double>(frame));
      }
    }
    const FrameMatrix filled = fill_cubic_spline(single_axis(knots.back() + 1, knots, y));
    const std::vector<double> reference = dense_not_a_knot(x, y, gap_frames);
    for (std::size_t g = 0; g < gap_frames.size(); ++g) {
      ASSERT_NEAR(filled(static_cast<std::ptrdiff_t>(gap_frames[g]), 0), reference[g], 1e-9)
          << "seed=" << seed << " frame=" << gap_frames[g];
    }
  }
}

// Error on A sin(w t + phi), t in frames, with interior gaps of at most L frames (knot spacing
// h <= L + 1). Hall & Meyer (1976): the complete (clamped) spline s_c has
// |f - s_c| <= 5/384 h^4 |f''''| = 5/384 h^4 A w^4. The not-a-knot spline differs from s_c by a
// spline e vanishing at every knot, whose knot slopes obey
// h_i e'_{i-1} + 2 (h_{i-1} + h_i) e'_i + h_{i-1} e'_{i+1} = 0, hence |e'_i| <= max of its
// neighbours / 2: the end-condition error decays at least like 2^-k over k knots. Gaps start >= 40
// unit-spaced knots from either end, so that term (<= 2^-40 h/4 times an O(A w) end slope error) is
// covered by a 1e-9 A allowance. Linear interpolation would err by up to w^2 h^2 / 8 A, ~8x the
// bound here.
TEST(FillCubicSpline, SineErrorWithinHallMeyerBound) {
  for (std::uint64_t seed = 0; seed < 40; ++seed) {
    std::mt19937_64 rng(seed + 1000);
    std::uniform_real_distribution<double> amplitude(1.0, 500.0);
    std::uniform_real_distribution<double> phase(0.0, 2.0 * std::numbers::pi);
    std::uniform_real_distribution<double> period_frames(30.0, 60.0);
    std::uniform_int_distribution<std::ptrdiff_t> max_gap(2, 7);
    const std::ptrdiff_t frame_count = 400;
    const std::ptrdiff_t margin = 40;
    const double a = amplitude(rng);
    const double w = 2.0 * std::numbers::pi / period_frames(rng);
    const double phi = phase(rng);
    const std::ptrdiff_t longest = max_gap(rng);

    FrameMatrix truth(frame_count, 3);
    for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
      truth.row(frame) << a * std::sin(w * static_cast<double>(frame) + phi), 0.0, 0.0;
    }
    testing::ObservationMask mask = testing::random_gaps(rng, frame_count, 1, 0.2, longest);
    for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
      if (frame < margin || frame >= frame_count - margin) mask.set(frame, 0, true);
    }
    std::ptrdiff_t max_spacing = 1;
    std::ptrdiff_t previous = 0;
    for (std::ptrdiff_t frame = 1; frame < frame_count; ++frame) {
      if (!mask.at(frame, 0)) continue;
      max_spacing = std::max(max_spacing, frame - previous);
      previous = frame;
    }
    const double h = static_cast<double>(max_spacing);
    const double bound = 5.0 / 384.0 * std::pow(h, 4) * a * std::pow(w, 4) + 1e-9 * a;

    const FrameMatrix filled = fill_cubic_spline(testing::apply_mask(truth, mask));
    double worst = 0.0;
    for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
      worst = std::max(worst, std::abs(filled(frame, 0) - truth(frame, 0)));
    }
    EXPECT_LE(worst, bound) << "seed=" << seed << " h=" << h << " w=" << w;
  }
}

TEST(FillCubicSpline, NeverObservedStaysNaNAndEdgesHeld) {
  FrameMatrix frames = FrameMatrix::Constant(8, 6, kNaN);
  for (const std::ptrdiff_t frame : {2, 3, 5, 6}) {
    const double t = static_cast<double>(frame);
    frames.row(frame).head(3) << t * t * t, -t, 2.0;
  }
  frames(4, 4) = 1.0;
  const FrameMatrix filled = fill_cubic_spline(frames);
  testing::expect_observed_passthrough(frames, filled);
  EXPECT_TRUE(testing::marker_all_nan(filled, 1));
  EXPECT_NEAR(filled(4, 0), 64.0, 1e-12);
  EXPECT_NEAR(filled(4, 1), -4.0, 1e-12);
  EXPECT_DOUBLE_EQ(filled(0, 0), 8.0);
  EXPECT_DOUBLE_EQ(filled(1, 1), -2.0);
  EXPECT_DOUBLE_EQ(filled(7, 0), 216.0);
}

}  // namespace
}  // namespace markerfill::engine
