#include "markerfill/engine/relational_predictor.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "synthetic.hpp"

namespace markerfill::engine {
namespace {

// Law: a marker of a rigid cluster moved rigidly is recovered exactly (to rounding), for every
// direction, many seeds, gap positions and lengths, even with free markers in the trial.
TEST(RelationalPredictor, RecoversARigidClusterExactly) {
  for (unsigned seed = 1; seed <= 8; ++seed) {
    const FrameMatrix truth = testing::rigid_cluster(400, 5, 4, seed);
    FrameMatrix y = truth;
    const Gap gap{static_cast<Eigen::Index>(seed % 5), 30 + 25 * seed, 10 + 18 * seed};
    testing::punch_gap(y, gap.marker, gap.start_frame, gap.length_frames);
    for (RelationalDirection direction :
         {RelationalDirection::forward, RelationalDirection::backward,
          RelationalDirection::bidirectional}) {
      RelationalOptions options;
      options.direction = direction;
      options.max_neighbours = 3;
      const RelationalPredictor predictor(y, options);
      const std::optional<GapPrediction> p = predictor.predict(gap);
      ASSERT_TRUE(p.has_value()) << "seed " << seed;
      const double error =
          (p->positions - truth.block(gap.start_frame, 3 * gap.marker, gap.length_frames, 3))
              .cwiseAbs()
              .maxCoeff();
      EXPECT_LT(error, 1e-6) << "seed " << seed << " direction " << static_cast<int>(direction);
    }
  }
}

// With fewer than 3 neighbours the fill is translation only: exact for a translating cluster.
TEST(RelationalPredictor, TranslationOnlyWithTwoNeighbours) {
  for (unsigned seed = 1; seed <= 4; ++seed) {
    const FrameMatrix truth = testing::rigid_cluster(300, 3, 0, seed, true);
    FrameMatrix y = truth;
    const Gap gap{0, 50, 60 + 10 * seed};
    testing::punch_gap(y, 0, gap.start_frame, gap.length_frames);
    const RelationalPredictor predictor(y);
    const std::optional<GapPrediction> p = predictor.predict(gap);
    ASSERT_TRUE(p.has_value());
    EXPECT_LT((p->positions - truth.block(50, 0, gap.length_frames, 3)).cwiseAbs().maxCoeff(),
              1e-6);
  }
}

// The free markers in the trial would ruin the fit; the distance-variance choice skips them.
TEST(RelationalPredictor, ChoosesTheRigidNeighbours) {
  const FrameMatrix truth = testing::rigid_cluster(500, 4, 8, 11);
  FrameMatrix y = truth;
  const Gap gap{1, 200, 120};
  testing::punch_gap(y, 1, gap.start_frame, gap.length_frames);
  RelationalOptions options;
  options.max_neighbours = 3;
  const std::optional<GapPrediction> p = RelationalPredictor(y, options).predict(gap);
  ASSERT_TRUE(p.has_value());
  EXPECT_LT((p->positions - truth.block(200, 3, 120, 3)).cwiseAbs().maxCoeff(), 1e-6);
  // Too many neighbours takes free markers in, and the error is then far from zero.
  options.max_neighbours = 11;
  const std::optional<GapPrediction> all = RelationalPredictor(y, options).predict(gap);
  ASSERT_TRUE(all.has_value());
  EXPECT_GT((all->positions - truth.block(200, 3, 120, 3)).cwiseAbs().maxCoeff(), 1.0);
}

TEST(RelationalPredictor, SaysWhenItCannotServe) {
  const FrameMatrix truth = testing::rigid_cluster(200, 1, 0, 3);  // a lone marker: no neighbour
  FrameMatrix y = truth;
  testing::punch_gap(y, 0, 50, 20);
  EXPECT_FALSE(RelationalPredictor(y).predict(Gap{0, 50, 20}).has_value());

  FrameMatrix lead = testing::rigid_cluster(200, 4, 0, 3);
  testing::punch_gap(lead, 2, 0, 30);  // leading gap: nothing before it
  RelationalOptions forward;
  forward.direction = RelationalDirection::forward;
  EXPECT_FALSE(RelationalPredictor(lead, forward).predict(Gap{2, 0, 30}).has_value());
  EXPECT_TRUE(RelationalPredictor(lead).predict(Gap{2, 0, 30}).has_value());  // backward side

  FrameMatrix together = testing::rigid_cluster(200, 3, 0, 3);
  for (Eigen::Index k = 0; k < 3; ++k) testing::punch_gap(together, k, 80, 40);  // all hidden
  EXPECT_FALSE(RelationalPredictor(together).predict(Gap{0, 80, 40}).has_value());
}

}  // namespace
}  // namespace markerfill::engine
