#include "markerfill/engine/gap_fusion.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "markerfill/engine/offline_filler.hpp"
#include "synthetic.hpp"

namespace markerfill::engine {
namespace {

// Predicts the truth plus a fixed offset (0 = perfect), for any gap.
class OffsetPredictor final : public GapPredictor {
 public:
  OffsetPredictor(const FrameMatrix& truth, double offset, PredictorBits bit)
      : truth_(truth), offset_(offset), bit_(bit) {}
  [[nodiscard]] PredictorBits bit() const override { return bit_; }
  [[nodiscard]] std::optional<GapPrediction> predict(const Gap& gap) const override {
    GapPrediction p;
    p.positions = truth_.block(gap.start_frame, 3 * gap.marker, gap.length_frames, 3);
    p.positions.array() += offset_;
    p.variance = Vector::Constant(gap.length_frames, 1.0);
    return p;
  }

 private:
  const FrameMatrix& truth_;
  double offset_;
  PredictorBits bit_;
};

PredictorSet perfect_and_poor(const FrameMatrix& truth, double poor_offset, bool perfect_first) {
  PredictorSet set;
  std::unique_ptr<GapPredictor> perfect =
      std::make_unique<OffsetPredictor>(truth, 0.0, predictor_relational);
  std::unique_ptr<GapPredictor> poor =
      std::make_unique<OffsetPredictor>(truth, poor_offset, predictor_subspace);
  if (perfect_first) {
    set.push_back(std::move(perfect));
    set.push_back(std::move(poor));
  } else {
    set.push_back(std::move(poor));
    set.push_back(std::move(perfect));
  }
  return set;
}

// Law: fusing a perfect and a poor predictor returns the perfect one, with its bit and a zero
// measured error, whatever the order and however poor the other.
TEST(GapFusion, PerfectAndPoorGivesThePerfectOne) {
  for (unsigned seed = 1; seed <= 6; ++seed) {
    const FrameMatrix truth = testing::low_rank_motion(600, 6, 3, 0.5, seed);
    FrameMatrix y = truth;
    const Gap gap{static_cast<Eigen::Index>(seed % 6), 200 + 20 * seed, 10 + 15 * seed};
    testing::punch_gap(y, gap.marker, gap.start_frame, gap.length_frames);
    const LeaveOutPlan plan = plan_leave_out(y, {gap}, FusionOptions{});
    ASSERT_FALSE(plan.pseudo[0].empty());
    for (bool perfect_first : {true, false}) {
      const double poor = 0.1 * seed * seed;
      const PredictorSet real = perfect_and_poor(truth, poor, perfect_first);
      const PredictorSet pseudo = perfect_and_poor(truth, poor, perfect_first);
      const std::optional<FusedGap> fused =
          fuse_gap(gap, plan.pseudo[0], y, real, pseudo, FusionOptions{});
      ASSERT_TRUE(fused.has_value());
      EXPECT_EQ(fused->predictors, predictor_relational);
      EXPECT_EQ(fused->positions,
                truth.block(gap.start_frame, 3 * gap.marker, gap.length_frames, 3));
      EXPECT_LT(fused->measured_rms, 1e-9);
    }
  }
}

// Two equally biased predictors with opposite offsets: the mix cancels the bias, so fusion
// mixes them and names both.
TEST(GapFusion, MixesPredictorsWhoseErrorsCancel) {
  const FrameMatrix truth = testing::low_rank_motion(500, 4, 2, 0.0, 5);
  FrameMatrix y = truth;
  const Gap gap{2, 200, 30};
  testing::punch_gap(y, 2, 200, 30);
  const LeaveOutPlan plan = plan_leave_out(y, {gap}, FusionOptions{});
  const auto make = [&]() {
    PredictorSet set;
    set.push_back(std::make_unique<OffsetPredictor>(truth, 4.0, predictor_subspace));
    set.push_back(std::make_unique<OffsetPredictor>(truth, -4.0, predictor_relational));
    return set;
  };
  const std::optional<FusedGap> fused =
      fuse_gap(gap, plan.pseudo[0], y, make(), make(), FusionOptions{});
  ASSERT_TRUE(fused.has_value());
  EXPECT_EQ(fused->predictors, predictor_subspace | predictor_relational);
  EXPECT_LT((fused->positions - truth.block(200, 6, 30, 3)).cwiseAbs().maxCoeff(), 1e-9);
}

// Predicts the truth on every gap but one (starting at `failing_start`), where it is off by
// `offset` in every coordinate: perfect on the pseudo gaps, wrong on the real gap.
class FailsOnOneGapPredictor final : public GapPredictor {
 public:
  FailsOnOneGapPredictor(const FrameMatrix& truth, Eigen::Index failing_start, double offset,
                         PredictorBits bit)
      : truth_(truth), failing_start_(failing_start), offset_(offset), bit_(bit) {}
  [[nodiscard]] PredictorBits bit() const override { return bit_; }
  [[nodiscard]] std::optional<GapPrediction> predict(const Gap& gap) const override {
    GapPrediction p;
    p.positions = truth_.block(gap.start_frame, 3 * gap.marker, gap.length_frames, 3);
    if (gap.start_frame == failing_start_) p.positions.array() += offset_;
    p.variance = Vector::Constant(gap.length_frames, 1.0);
    return p;
  }

 private:
  const FrameMatrix& truth_;
  Eigen::Index failing_start_;
  double offset_;
  PredictorBits bit_;
};

// Pseudo gaps unlike the gap: both predictors are perfect on them, but one is off by c on the
// gap itself. Their mix is then off by c / 2 per coordinate, and the disagreement (c / 2 from
// each) says so: the reported 1σ has RMS sd_scale · c / 2, not the measured 0; when the
// predictors agree on the gap too it stays 0.
TEST(GapFusion, DisagreementOnTheGapRaisesItsSdToTheErrorItImplies) {
  const FrameMatrix truth = testing::low_rank_motion(600, 5, 3, 0.5, 11);
  FrameMatrix y = truth;
  const Gap gap{1, 300, 40};
  testing::punch_gap(y, gap.marker, gap.start_frame, gap.length_frames);
  const LeaveOutPlan plan = plan_leave_out(y, {gap}, FusionOptions{});
  ASSERT_FALSE(plan.pseudo[0].empty());
  const FusionOptions options;
  for (double c : {0.0, 2.0, 30.0}) {
    const auto make = [&]() {
      PredictorSet set;
      set.push_back(std::make_unique<OffsetPredictor>(truth, 0.0, predictor_relational));
      set.push_back(
          std::make_unique<FailsOnOneGapPredictor>(truth, gap.start_frame, c, predictor_subspace));
      return set;
    };
    const std::optional<FusedGap> fused = fuse_gap(gap, plan.pseudo[0], y, make(), make(), options);
    ASSERT_TRUE(fused.has_value());
    EXPECT_LT(fused->measured_rms, 1e-9);
    const GapPositions error =
        fused->positions - truth.block(gap.start_frame, 3 * gap.marker, gap.length_frames, 3);
    EXPECT_NEAR(error.cwiseAbs().maxCoeff(), c / 2.0, 1e-9);  // the mix of the two
    const double sd_rms =
        std::sqrt(fused->sd.squaredNorm() / static_cast<double>(gap.length_frames));
    EXPECT_NEAR(sd_rms, options.sd_scale * c / 2.0, 1e-9 + 1e-12 * c) << "c " << c;
  }
}

// The plan hides, for each gap, stretches of the same marker set and length where they were
// observed, with observed frames around them, never overlapping for one marker.
TEST(GapFusion, LeaveOutPlanHidesObservedStretchesOfTheSameShape) {
  const FrameMatrix truth = testing::low_rank_motion(800, 5, 3, 0.0, 2);
  FrameMatrix y = truth;
  std::vector<Gap> gaps = {{0, 100, 40}, {1, 100, 40}, {3, 400, 25}, {3, 600, 60}};
  for (const Gap& g : gaps) testing::punch_gap(y, g.marker, g.start_frame, g.length_frames);
  FusionOptions options;
  options.max_hidden_fraction = 1.0;
  const LeaveOutPlan plan = plan_leave_out(y, gaps, options);
  std::vector<std::vector<int>> use(800, std::vector<int>(5, 0));
  for (std::size_t g = 0; g < gaps.size(); ++g) {
    EXPECT_EQ(plan.pseudo[g].size(), 4U) << g;
    for (const Gap& q : plan.pseudo[g]) {
      EXPECT_EQ(q.marker, gaps[g].marker);
      EXPECT_EQ(q.length_frames, gaps[g].length_frames);
      EXPECT_TRUE(marker_observed(plan.frames, q.start_frame - 1, q.marker));
      EXPECT_TRUE(marker_observed(plan.frames, q.end_frame(), q.marker));
      for (Eigen::Index u = q.start_frame; u < q.end_frame(); ++u) {
        EXPECT_TRUE(marker_observed(y, u, q.marker));
        EXPECT_FALSE(marker_observed(plan.frames, u, q.marker));
        // The two-marker gap is simulated as a two-marker gap.
        if (g < 2) {
          EXPECT_FALSE(marker_observed(plan.frames, u, 1 - q.marker));
        }
        ++use[static_cast<std::size_t>(u)][static_cast<std::size_t>(q.marker)];
      }
    }
  }
  // Markers 0 and 1 share one simulation per interval; marker 3's pseudo gaps are disjoint.
  for (const auto& row : use) {
    for (int k : {0, 1, 3}) EXPECT_LE(row[static_cast<std::size_t>(k)], 1);
  }
}

// The pseudo gaps never cover more than max_hidden_fraction of the frames, and every gap gets
// its first pseudo gap before any gets a second (so none is left out while the budget lasts).
TEST(GapFusion, LeaveOutPlanKeepsItsBudgetAndSharesIt) {
  const FrameMatrix truth = testing::low_rank_motion(1000, 6, 3, 0.0, 4);
  FrameMatrix y = truth;
  std::vector<Gap> gaps;
  for (Eigen::Index k = 0; k < 6; ++k) gaps.push_back(Gap{k, 100 + 140 * k, 50});
  for (const Gap& g : gaps) testing::punch_gap(y, g.marker, g.start_frame, g.length_frames);
  for (double fraction : {0.3, 0.5}) {
    FusionOptions options;
    options.max_hidden_fraction = fraction;
    const LeaveOutPlan plan = plan_leave_out(y, gaps, options);
    std::vector<std::uint8_t> touched(1000, 0);
    std::size_t fewest = 99;
    std::size_t most = 0;
    for (const std::vector<Gap>& pseudo : plan.pseudo) {
      fewest = std::min(fewest, pseudo.size());
      most = std::max(most, pseudo.size());
      for (const Gap& q : pseudo) {
        for (Eigen::Index u = q.start_frame; u < q.end_frame(); ++u)
          touched[static_cast<std::size_t>(u)] = 1;
      }
    }
    Eigen::Index count = 0;
    for (std::uint8_t t : touched) count += t;
    EXPECT_LE(count, static_cast<Eigen::Index>(fraction * 1000));
    EXPECT_GE(fewest, 1U);  // every gap got its nearest pseudo gap first
    EXPECT_LE(most, 4U);
  }
}

// A gap with no room for a pseudo gap of its length gets shorter ones (half, then a quarter),
// never below min_pseudo_fraction of it; with min_pseudo_fraction 1 it gets none.
TEST(GapFusion, LeaveOutPlanFallsBackToShorterPseudoGaps) {
  for (Eigen::Index length : {120, 150, 170}) {
    const FrameMatrix truth = testing::low_rank_motion(400, 4, 2, 0.0, 6);
    FrameMatrix y = truth;
    const Gap gap{1, 140, length};  // 140 frames before it, 400 - 140 - length after
    testing::punch_gap(y, 1, gap.start_frame, gap.length_frames);
    FusionOptions options;
    options.max_hidden_fraction = 1.0;
    const LeaveOutPlan plan = plan_leave_out(y, {gap}, options);
    const Eigen::Index room = std::max<Eigen::Index>(gap.start_frame, 400 - gap.end_frame());
    ASSERT_FALSE(plan.pseudo[0].empty()) << length;
    for (const Gap& q : plan.pseudo[0]) {
      EXPECT_LE(q.length_frames, length);
      EXPECT_GE(4 * q.length_frames, length);
      EXPECT_EQ(q.length_frames == length, length + std::max<Eigen::Index>(2, length / 4) < room)
          << length;
      for (Eigen::Index u = q.start_frame; u < q.end_frame(); ++u)
        EXPECT_TRUE(marker_observed(y, u, 1));
    }
    options.min_pseudo_fraction = 1.0;
    const LeaveOutPlan strict = plan_leave_out(y, {gap}, options);
    for (const Gap& q : strict.pseudo[0]) EXPECT_EQ(q.length_frames, length);
  }
}

// The fused fill of a rigid-cluster trial: the relational fill is exact there, fusion finds it.
// Both rigid-motion predictors are exact on a rigid cluster (the relational fill moves the marker
// with its neighbours; the exemplar finds the same local position in every library frame): the
// fill is exact and names one of them, never the smoother alone.
TEST(GapFusion, FusedFillOfARigidTrialIsExactAndNamesARigidPredictor) {
  const FrameMatrix truth = testing::rigid_cluster(900, 6, 3, 9);  // markers 0–5 rigid
  FrameMatrix y = truth;
  testing::punch_gap(y, 5, 400, 90);
  FillReport report;
  const FillResult r = fill_offline(y, FillOptions{}, &report);
  EXPECT_EQ(report.fused_gaps, 1);
  EXPECT_LT((r.positions.block(400, 15, 90, 3) - truth.block(400, 15, 90, 3)).cwiseAbs().maxCoeff(),
            1e-6);
  ASSERT_EQ(r.predictors.size(), r.states.size());
  EXPECT_NE(r.predictors[static_cast<std::size_t>(450 * 9 + 5)] &
                (predictor_relational | predictor_exemplar),
            0);
  EXPECT_EQ(r.predictors[static_cast<std::size_t>(450 * 9 + 4)], predictor_none);  // observed
}

}  // namespace
}  // namespace markerfill::engine
