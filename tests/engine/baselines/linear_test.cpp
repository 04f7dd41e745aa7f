#include "markerfill/engine/baselines/linear.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <vector>

#include "baseline_test_support.hpp"

namespace markerfill::engine::baselines {
namespace {

using testing::kNaN;

TEST(FillLinear, HandCheckedTinyMatrix) {
  FrameMatrix frames(6, 9);
  // clang-format off
  frames <<
    1, 2, 3,         7, kNaN, 7,          kNaN, 5, kNaN,
    kNaN, kNaN, kNaN, 0, 0, 0,             kNaN, kNaN, kNaN,
    kNaN, 1, kNaN,   kNaN, kNaN, kNaN,    kNaN, kNaN, kNaN,
    4, 8, 0,         1, -2, 4,            kNaN, kNaN, kNaN,
    5, 10, -1,       1, 1, 1,             kNaN, kNaN, kNaN,
    kNaN, kNaN, kNaN, kNaN, kNaN, kNaN,   kNaN, kNaN, kNaN;
  // clang-format on
  const FrameMatrix filled = fill_linear(frames);

  FrameMatrix expected(6, 9);
  // Marker 0: frames 1, 2 are 1/3 and 2/3 of the way from frame 0 to frame 3 (frame 2's lone
  // finite y does not make it observed); frame 5 holds frame 4. Marker 1: frame 0 (partially
  // finite) holds frame 1, frame 2 is the midpoint of frames 1 and 3, frame 5 holds frame 4.
  // Marker 2 is never fully observed.
  // clang-format off
  expected <<
    1, 2, 3,     0, 0, 0,     kNaN, kNaN, kNaN,
    2, 4, 2,     0, 0, 0,     kNaN, kNaN, kNaN,
    3, 6, 1,     0.5, -1, 2,  kNaN, kNaN, kNaN,
    4, 8, 0,     1, -2, 4,    kNaN, kNaN, kNaN,
    5, 10, -1,   1, 1, 1,     kNaN, kNaN, kNaN,
    5, 10, -1,   1, 1, 1,     kNaN, kNaN, kNaN;
  // clang-format on
  for (std::ptrdiff_t row = 0; row < 6; ++row) {
    for (std::ptrdiff_t col = 0; col < 9; ++col) {
      if (std::isnan(expected(row, col))) {
        EXPECT_TRUE(std::isnan(filled(row, col))) << row << "," << col;
      } else {
        EXPECT_NEAR(filled(row, col), expected(row, col), 1e-14) << row << "," << col;
      }
    }
  }
}

// Piecewise-linear signals whose breakpoints are all observed are reproduced exactly inside
// gaps; leading / trailing gaps equal the first / last observed sample.
TEST(FillLinear, ExactOnPiecewiseLinearSignals) {
  for (const std::ptrdiff_t frame_count : {2, 7, 50, 300}) {
    for (const std::ptrdiff_t marker_count : {1, 3, 10}) {
      for (std::uint64_t seed = 0; seed < 20; ++seed) {
        std::mt19937_64 rng(seed * 7919 +
                            static_cast<std::uint64_t>(frame_count * 31 + marker_count));
        std::uniform_real_distribution<double> value(-1000.0, 1000.0);
        std::bernoulli_distribution is_breakpoint(0.08);

        FrameMatrix truth(frame_count, 3 * marker_count);
        std::vector<std::vector<std::ptrdiff_t>> breakpoints(
            static_cast<std::size_t>(marker_count));
        for (std::ptrdiff_t marker = 0; marker < marker_count; ++marker) {
          auto& points = breakpoints[static_cast<std::size_t>(marker)];
          points.push_back(0);
          for (std::ptrdiff_t frame = 1; frame + 1 < frame_count; ++frame) {
            if (is_breakpoint(rng)) points.push_back(frame);
          }
          if (frame_count > 1) points.push_back(frame_count - 1);
          for (std::ptrdiff_t axis = 0; axis < 3; ++axis) {
            Vector knot_values(static_cast<std::ptrdiff_t>(points.size()));
            for (std::ptrdiff_t i = 0; i < knot_values.size(); ++i) knot_values(i) = value(rng);
            for (std::size_t i = 0; i < points.size(); ++i) {
              const auto knot = static_cast<std::ptrdiff_t>(i);
              truth(points[i], 3 * marker + axis) = knot_values(knot);
              if (i + 1 == points.size()) break;
              const double span = static_cast<double>(points[i + 1] - points[i]);
              for (std::ptrdiff_t frame = points[i] + 1; frame < points[i + 1]; ++frame) {
                const double t = static_cast<double>(frame - points[i]) / span;
                truth(frame, 3 * marker + axis) =
                    (1.0 - t) * knot_values(knot) + t * knot_values(knot + 1);
              }
            }
          }
        }

        testing::ObservationMask mask =
            testing::random_gaps(rng, frame_count, marker_count, 0.1, 12);
        // Breakpoints strictly inside the observed span must be observed; the end points may be
        // missing (then the edge is held, checked below).
        for (std::ptrdiff_t marker = 0; marker < marker_count; ++marker) {
          for (const std::ptrdiff_t frame : breakpoints[static_cast<std::size_t>(marker)]) {
            if (frame != 0 && frame != frame_count - 1) mask.set(frame, marker, true);
          }
        }
        const FrameMatrix input = testing::apply_mask(truth, mask);
        const FrameMatrix filled = fill_linear(input);
        testing::expect_observed_passthrough(input, filled);

        for (std::ptrdiff_t marker = 0; marker < marker_count; ++marker) {
          std::ptrdiff_t first = -1;
          std::ptrdiff_t last = -1;
          for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
            if (!mask.at(frame, marker)) continue;
            if (first < 0) first = frame;
            last = frame;
          }
          if (first < 0) {
            EXPECT_TRUE(testing::marker_all_nan(filled, marker));
            continue;
          }
          // Only breakpoints that bound the observed span matter for exactness: a missing end
          // breakpoint lies in an edge gap, which is held rather than interpolated.
          for (std::ptrdiff_t frame = 0; frame < frame_count; ++frame) {
            for (std::ptrdiff_t axis = 0; axis < 3; ++axis) {
              const std::ptrdiff_t col = 3 * marker + axis;
              const double expected = frame < first  ? truth(first, col)
                                      : frame > last ? truth(last, col)
                                                     : truth(frame, col);
              ASSERT_NEAR(filled(frame, col), expected, 1e-9)
                  << "T=" << frame_count << " seed=" << seed << " frame=" << frame;
            }
          }
        }
      }
    }
  }
}

TEST(FillLinear, NeverObservedMarkerStaysNaNAndDoesNotAffectOthers) {
  FrameMatrix frames = FrameMatrix::Constant(5, 6, kNaN);
  frames.row(0).head(3) << 1, 1, 1;
  frames.row(4).head(3) << 5, 9, -3;
  frames(2, 3) = 42.0;  // a lone finite coordinate does not make marker 1 observed
  const FrameMatrix filled = fill_linear(frames);
  EXPECT_TRUE(testing::marker_all_nan(filled, 1));
  EXPECT_DOUBLE_EQ(filled(2, 0), 3.0);
  EXPECT_DOUBLE_EQ(filled(2, 1), 5.0);
  EXPECT_DOUBLE_EQ(filled(2, 2), -1.0);
}

TEST(FillLinear, EmptyAndFullyObservedInputs) {
  const FrameMatrix empty(0, 6);
  EXPECT_EQ(fill_linear(empty).rows(), 0);
  FrameMatrix full(4, 3);
  full << 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12;
  const FrameMatrix filled = fill_linear(full);
  testing::expect_observed_passthrough(full, filled);
}

TEST(FillLinear, InfinityCountsAsMissing) {
  FrameMatrix frames(3, 3);
  const double inf = std::numeric_limits<double>::infinity();
  frames << 0, 0, 0, 1, inf, 1, 2, 4, 6;
  const FrameMatrix filled = fill_linear(frames);
  EXPECT_DOUBLE_EQ(filled(1, 0), 1.0);
  EXPECT_DOUBLE_EQ(filled(1, 1), 2.0);
  EXPECT_DOUBLE_EQ(filled(1, 2), 3.0);
}

}  // namespace
}  // namespace markerfill::engine::baselines
