#include "markerfill/app/gap_simulation.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <set>

namespace markerfill::app {
namespace {

using engine::FrameMatrix;

// Random walk positions with random occlusion runs (NaN), reproducible from the seed.
FrameMatrix synthetic_trial(Eigen::Index frames, Eigen::Index markers, std::uint64_t seed,
                            double hole_rate) {
  GapRng rng(seed);
  const auto uniform = [&rng]() { return static_cast<double>(rng.below(1000000)) / 1e6; };
  FrameMatrix out(frames, 3 * markers);
  for (Eigen::Index c = 0; c < out.cols(); ++c) {
    double value = 100.0 * uniform();
    for (Eigen::Index t = 0; t < frames; ++t) {
      value += uniform() - 0.5;
      out(t, c) = value;
    }
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (Eigen::Index m = 0; m < markers; ++m) {
    for (Eigen::Index t = 0; t < frames; ++t) {
      if (uniform() < hole_rate) {
        const Eigen::Index length = 1 + static_cast<Eigen::Index>(rng.below(8));
        out.block(t, 3 * m, std::min(length, frames - t), 3).setConstant(nan);
        t += length;
      }
    }
  }
  return out;
}

void expect_valid_gap(const FrameMatrix& frames, const SimulatedGap& gap, const GapRequest& request,
                      Eigen::Index earliest) {
  EXPECT_EQ(gap.length_frames, request.length_frames);
  EXPECT_GE(gap.start_frame, std::max<Eigen::Index>(1, earliest));
  EXPECT_LE(gap.start_frame + gap.length_frames, frames.rows() - 1);
  EXPECT_EQ(gap.blackout, request.marker_count == 0);
  if (request.marker_count > 0) {
    EXPECT_EQ(static_cast<Eigen::Index>(gap.markers.size()), request.marker_count);
  } else {
    EXPECT_FALSE(gap.markers.empty());
  }
  EXPECT_TRUE(std::is_sorted(gap.markers.begin(), gap.markers.end()));
  EXPECT_EQ(std::set<Eigen::Index>(gap.markers.begin(), gap.markers.end()).size(),
            gap.markers.size());
  for (Eigen::Index m : gap.markers) {
    for (Eigen::Index t = gap.start_frame - 1; t <= gap.start_frame + gap.length_frames; ++t) {
      EXPECT_TRUE(engine::marker_observed(frames, t, m)) << "marker " << m << " frame " << t;
    }
  }
}

TEST(GapRng, BelowStaysInRangeAndIsReproducible) {
  for (std::uint64_t n : {1ULL, 2ULL, 3ULL, 7ULL, 1000ULL, (1ULL << 63) + 5}) {
    GapRng a(42);
    GapRng b(42);
    for (int i = 0; i < 200; ++i) {
      const std::uint64_t x = a.below(n);
      EXPECT_LT(x, n);
      EXPECT_EQ(x, b.below(n));
    }
  }
  EXPECT_NE(GapRng(1).next(), GapRng(2).next());
  EXPECT_NE(derive_seed(1, 0, 0), derive_seed(1, 0, 1));
  EXPECT_NE(derive_seed(1, 0, 0), derive_seed(1, 1, 0));
  EXPECT_EQ(derive_seed(7, 3, 9), derive_seed(7, 3, 9));
}

TEST(GapRng, BelowIsRoughlyUniform) {
  GapRng rng(5);
  std::vector<int> counts(6, 0);
  const int draws = 60000;
  for (int i = 0; i < draws; ++i) ++counts[rng.below(6)];
  for (int c : counts) EXPECT_NEAR(c, draws / 6, 500);  // ~6 sd of a binomial count
}

TEST(GapPlanner, DrawnGapsAreInteriorObservedAndExactlyPunched) {
  for (std::uint64_t seed = 1; seed <= 12; ++seed) {
    for (const auto& [frames, markers] :
         {std::pair<Eigen::Index, Eigen::Index>{60, 3}, {200, 10}, {500, 25}}) {
      const FrameMatrix trial = synthetic_trial(frames, markers, seed, 0.01);
      const Eigen::Index earliest = static_cast<Eigen::Index>(seed % 3) * 5;
      const GapPlanner planner(trial, earliest);
      GapRng rng(seed * 977);
      for (const GapRequest request : {GapRequest{1, 1}, GapRequest{5, 2}, GapRequest{12, 3},
                                       GapRequest{20, 0}, GapRequest{3, markers}}) {
        const std::optional<SimulatedGap> gap = planner.draw(request, 0, {}, rng);
        EXPECT_EQ(gap.has_value(), planner.feasible(request));
        if (!gap) continue;
        expect_valid_gap(trial, *gap, request, earliest);

        FrameMatrix punched = trial;
        punch_gap(punched, *gap);
        for (Eigen::Index t = 0; t < frames; ++t) {
          const bool in_gap = t >= gap->start_frame && t < gap->start_frame + gap->length_frames;
          for (Eigen::Index m = 0; m < markers; ++m) {
            const bool hidden =
                in_gap && (gap->blackout || std::find(gap->markers.begin(), gap->markers.end(),
                                                      m) != gap->markers.end());
            for (int axis = 0; axis < 3; ++axis) {
              const double before = trial(t, 3 * m + axis);
              const double after = punched(t, 3 * m + axis);
              if (hidden) {
                EXPECT_TRUE(std::isnan(after));
              } else if (std::isnan(before)) {
                EXPECT_TRUE(std::isnan(after));
              } else {
                EXPECT_EQ(before, after);
              }
            }
          }
        }
      }
    }
  }
}

TEST(GapPlanner, StartsCoverTheWholeAllowedRange) {
  const FrameMatrix trial = synthetic_trial(100, 4, 3, 0.0);
  const GapPlanner planner(trial, 10);
  GapRng rng(11);
  Eigen::Index lowest = 1000;
  Eigen::Index highest = -1;
  std::set<Eigen::Index> markers_seen;
  for (int i = 0; i < 2000; ++i) {
    const std::optional<SimulatedGap> gap = planner.draw({20, 1}, 0, {}, rng);
    ASSERT_TRUE(gap);
    lowest = std::min(lowest, gap->start_frame);
    highest = std::max(highest, gap->start_frame);
    markers_seen.insert(gap->markers.front());
  }
  EXPECT_EQ(lowest, 10);
  EXPECT_EQ(highest, 100 - 20 - 1);  // the frame after the gap must exist
  EXPECT_EQ(markers_seen.size(), 4U);
}

TEST(GapPlanner, InfeasibleRequestsAreRefused) {
  FrameMatrix trial = synthetic_trial(30, 3, 4, 0.0);
  const GapPlanner planner(trial, 0);
  GapRng rng(1);
  EXPECT_FALSE(planner.draw({29, 1}, 0, {}, rng));  // no frame left on both sides
  EXPECT_TRUE(planner.draw({28, 1}, 0, {}, rng));
  EXPECT_FALSE(planner.draw({5, 4}, 0, {}, rng));         // more markers than the trial has
  EXPECT_FALSE(planner.draw({5, 1}, 0, {{0, 29}}, rng));  // everything taken

  // A marker with a hole every 4 frames cannot take a 4-frame gap; the others can.
  for (Eigen::Index t = 0; t < trial.rows(); t += 4) {
    trial(t, 3) = std::numeric_limits<double>::quiet_NaN();
  }
  const GapPlanner holes(trial, 0);
  for (int i = 0; i < 200; ++i) {
    const std::optional<SimulatedGap> gap = holes.draw({4, 2}, 0, {}, rng);
    ASSERT_TRUE(gap);
    EXPECT_EQ(gap->markers, (std::vector<Eigen::Index>{0, 2}));
  }
  EXPECT_FALSE(holes.feasible({4, 3}));
}

TEST(SimulateRepeat, PacksNonOverlappingGapsAndPlacesEachRequestOnce) {
  for (std::uint64_t seed = 1; seed <= 20; ++seed) {
    const FrameMatrix trial = synthetic_trial(400, 8, seed, 0.005);
    const GapPlanner planner(trial, 0);
    const std::vector<GapRequest> requests = {{10, 1}, {10, 3}, {30, 1}, {30, 3}, {30, 0}, {60, 2}};
    const Eigen::Index margin = 15;
    for (std::size_t max_per_trial : {std::size_t{0}, std::size_t{1}, std::size_t{2}}) {
      GapRng rng(seed);
      const std::vector<PunchedTrial> copies =
          simulate_repeat(trial, planner, requests, margin, max_per_trial, rng);
      std::vector<int> placed(requests.size(), 0);
      for (const PunchedTrial& copy : copies) {
        ASSERT_FALSE(copy.gaps.empty());
        if (max_per_trial != 0) {
          EXPECT_LE(copy.gaps.size(), max_per_trial);
        }
        FrameMatrix expected = trial;
        for (std::size_t i = 0; i < copy.gaps.size(); ++i) {
          const SimulatedGap& a = copy.gaps[i];
          ++placed[a.condition];
          expect_valid_gap(trial, a, requests[a.condition], 0);
          punch_gap(expected, a);
          for (std::size_t j = i + 1; j < copy.gaps.size(); ++j) {
            const SimulatedGap& b = copy.gaps[j];
            const bool apart = a.start_frame + a.length_frames - 1 + margin < b.start_frame ||
                               b.start_frame + b.length_frames - 1 + margin < a.start_frame;
            EXPECT_TRUE(apart);
          }
        }
        // The copy holds exactly its gaps' hidden samples on top of the original holes.
        EXPECT_TRUE(((expected.array() == copy.frames.array()) ||
                     (expected.array().isNaN() && copy.frames.array().isNaN()))
                        .all());
      }
      for (std::size_t r = 0; r < requests.size(); ++r) {
        EXPECT_EQ(placed[r], planner.feasible(requests[r]) ? 1 : 0) << "request " << r;
      }
      if (max_per_trial == 1) {
        EXPECT_EQ(copies.size(), requests.size());
      }
    }
  }
}

TEST(SimulateRepeat, SameRngStateGivesTheSameGaps) {
  const FrameMatrix trial = synthetic_trial(300, 6, 9, 0.01);
  const GapPlanner planner(trial, 0);
  const std::vector<GapRequest> requests = {{10, 1}, {25, 2}, {40, 0}};
  GapRng a(123);
  GapRng b(123);
  GapRng c(124);
  const auto ga = simulate_repeat(trial, planner, requests, 10, 0, a);
  const auto gb = simulate_repeat(trial, planner, requests, 10, 0, b);
  const auto gc = simulate_repeat(trial, planner, requests, 10, 0, c);
  ASSERT_EQ(ga.size(), gb.size());
  bool differs = ga.size() != gc.size();
  for (std::size_t i = 0; i < ga.size(); ++i) {
    ASSERT_EQ(ga[i].gaps.size(), gb[i].gaps.size());
    for (std::size_t j = 0; j < ga[i].gaps.size(); ++j) {
      EXPECT_EQ(ga[i].gaps[j].start_frame, gb[i].gaps[j].start_frame);
      EXPECT_EQ(ga[i].gaps[j].markers, gb[i].gaps[j].markers);
      if (!differs && i < gc.size() && j < gc[i].gaps.size()) {
        differs = ga[i].gaps[j].start_frame != gc[i].gaps[j].start_frame ||
                  ga[i].gaps[j].markers != gc[i].gaps[j].markers;
      }
    }
  }
  EXPECT_TRUE(differs);
}

}  // namespace
}  // namespace markerfill::app
