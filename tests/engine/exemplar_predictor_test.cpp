#include "markerfill/engine/exemplar_predictor.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "markerfill/engine/relational_predictor.hpp"
#include "synthetic.hpp"

namespace markerfill::engine {
namespace {

double mean_error(const GapPositions& p, const FrameMatrix& truth, const Gap& gap) {
  return (p - truth.block(gap.start_frame, 3 * gap.marker, gap.length_frames, 3))
      .rowwise()
      .norm()
      .mean();
}

// Law: a marker of a rigid cluster is recovered exactly (to rounding): its local position is the
// same in every library frame, whatever the neighbours, the gap and the options.
TEST(ExemplarPredictor, RecoversARigidClusterExactly) {
  for (unsigned seed = 1; seed <= 8; ++seed) {
    const FrameMatrix truth = testing::rigid_cluster(500, 6, 2, seed);
    FrameMatrix y = truth;
    const Gap gap{static_cast<Eigen::Index>(seed % 6), 40 + 30 * seed, 15 + 20 * seed};
    testing::punch_gap(y, gap.marker, gap.start_frame, gap.length_frames);
    for (bool regression : {true, false}) {
      ExemplarOptions options;
      options.local_regression = regression;
      options.describing_markers = 5;  // the cluster alone: free markers are no pose
      const std::optional<GapPrediction> p = ExemplarPredictor(y, options).predict(gap);
      ASSERT_TRUE(p.has_value()) << "seed " << seed;
      EXPECT_LT((p->positions - truth.block(gap.start_frame, 3 * gap.marker, gap.length_frames, 3))
                    .cwiseAbs()
                    .maxCoeff(),
                1e-6)
          << "seed " << seed << " regression " << regression;
      EXPECT_TRUE(p->variance.allFinite());
    }
  }
}

// A limb marker with no rigid neighbour, over a gap as long as the joint's period: the relational
// fill drifts with the wrong segment, the nearest poses of the other cycles find it. Over seeds
// and gap positions, with 0.5 mm of marker noise.
TEST(ExemplarPredictor, FindsTheSamePoseInOtherCycles) {
  for (unsigned seed = 1; seed <= 6; ++seed) {
    const FrameMatrix truth = testing::articulated(1200, 120.0, seed, 0.5);
    FrameMatrix y = truth;
    const Gap gap{4, 400 + 40 * seed, 120};
    testing::punch_gap(y, gap.marker, gap.start_frame, gap.length_frames);
    const std::optional<GapPrediction> exemplar = ExemplarPredictor(y).predict(gap);
    const std::optional<GapPrediction> relational = RelationalPredictor(y).predict(gap);
    ASSERT_TRUE(exemplar.has_value() && relational.has_value()) << "seed " << seed;
    const double e = mean_error(exemplar->positions, truth, gap);
    const double r = mean_error(relational->positions, truth, gap);
    EXPECT_LT(e, 5.0) << "seed " << seed;
    EXPECT_LT(e, 0.25 * r) << "seed " << seed << ": exemplar " << e << " relational " << r;
  }
}

// The estimate does not depend on the order predict is called in (the caches are per predictor
// and keyed by what they hold); querying every query_stride-th gap frame and interpolating costs
// at most 1 mm against querying every frame (a joint cycle of 120 frames, as a stride at
// 100 Hz).
TEST(ExemplarPredictor, RepeatedAndStridedQueriesAgree) {
  const FrameMatrix truth = testing::articulated(1000, 120.0, 3);
  FrameMatrix y = truth;
  const Gap first{4, 300, 90};
  const Gap second{4, 650, 60};
  testing::punch_gap(y, 4, first.start_frame, first.length_frames);
  testing::punch_gap(y, 4, second.start_frame, second.length_frames);
  const ExemplarPredictor predictor(y);
  const std::optional<GapPrediction> a1 = predictor.predict(first);
  const std::optional<GapPrediction> b1 = predictor.predict(second);
  const std::optional<GapPrediction> a2 = predictor.predict(first);
  ASSERT_TRUE(a1 && b1 && a2);
  EXPECT_EQ(a1->positions, a2->positions);
  const std::optional<GapPrediction> b2 = ExemplarPredictor(y).predict(second);
  ASSERT_TRUE(b2);
  EXPECT_EQ(b1->positions, b2->positions);
  ExemplarOptions every_frame;
  every_frame.query_stride = 1;
  const std::optional<GapPrediction> fine = ExemplarPredictor(y, every_frame).predict(first);
  ASSERT_TRUE(fine);
  const double fine_error = mean_error(fine->positions, truth, first);
  const double strided_error = mean_error(a1->positions, truth, first);
  EXPECT_LT(fine_error, 3.0);
  EXPECT_LT(strided_error, fine_error + 1.0);
}

// The library's end offsets pin the estimate to the observed samples next to the gap: the first
// and last gap frames are within one frame's motion of them.
TEST(ExemplarPredictor, JoinsTheObservedEnds) {
  for (unsigned seed = 1; seed <= 4; ++seed) {
    const FrameMatrix truth = testing::articulated(800, 80.0, seed, 0.3);
    FrameMatrix y = truth;
    const Gap gap{4, 250 + 30 * seed, 120};
    testing::punch_gap(y, 4, gap.start_frame, gap.length_frames);
    const std::optional<GapPrediction> p = ExemplarPredictor(y).predict(gap);
    ASSERT_TRUE(p);
    const double step_before =
        (truth.row(gap.start_frame).segment<3>(12) - truth.row(gap.start_frame - 1).segment<3>(12))
            .norm();
    EXPECT_LT((p->positions.row(0) - truth.row(gap.start_frame).segment<3>(12)).norm(),
              2.0 * step_before + 2.0);
  }
}

TEST(ExemplarPredictor, SaysWhenItCannotServe) {
  // Two neighbours only: no local frame.
  const FrameMatrix small = testing::rigid_cluster(300, 3, 0, 5);
  FrameMatrix y = small;
  testing::punch_gap(y, 0, 100, 30);
  EXPECT_FALSE(ExemplarPredictor(y).predict(Gap{0, 100, 30}).has_value());
  // A library too small for min_nearest_frames (10 frames: k would be 5).
  const FrameMatrix short_trial = testing::rigid_cluster(60, 5, 0, 5);
  FrameMatrix z = short_trial;
  testing::punch_gap(z, 1, 10, 40);
  EXPECT_FALSE(ExemplarPredictor(z).predict(Gap{1, 10, 40}).has_value());
  // A neighbour that drops out in the gap is no frame marker: with only 2 left, no service.
  FrameMatrix w = small;
  testing::punch_gap(w, 0, 100, 30);
  testing::punch_gap(w, 1, 110, 5);
  EXPECT_FALSE(ExemplarPredictor(w).predict(Gap{0, 100, 30}).has_value());
}

// Edge gaps are served (one end's offset only) and stay within the trial's motion.
TEST(ExemplarPredictor, ServesEdgeGaps) {
  const FrameMatrix truth = testing::articulated(600, 60.0, 9);
  FrameMatrix y = truth;
  testing::punch_gap(y, 4, 0, 50);
  testing::punch_gap(y, 4, 560, 40);
  const ExemplarPredictor predictor(y);
  for (const Gap& gap : {Gap{4, 0, 50}, Gap{4, 560, 40}}) {
    const std::optional<GapPrediction> p = predictor.predict(gap);
    ASSERT_TRUE(p.has_value());
    EXPECT_LT(mean_error(p->positions, truth, gap), 3.0);
  }
}

}  // namespace
}  // namespace markerfill::engine
