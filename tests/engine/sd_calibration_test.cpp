// The calibration of the reported 1σ (FusionOptions: sd_scale, sd_length_exponent,
// prior_disagreement_factor, prior_sd_scale; docs/accuracy-fusion.md, "Coverage of the
// reported sd"): Gaussian gap errors are covered at 68 / 95 %, and the calibration never moves a
// filled position.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <random>

#include "markerfill/engine/gap_fusion.hpp"
#include "markerfill/engine/offline_filler.hpp"
#include "markerfill/formats/trial_io.hpp"
#include "synthetic.hpp"

namespace markerfill::engine {
namespace {

// The truth plus a Brownian bridge pinned at the gap's observed ends, per axis, with a step sd
// of `step_sd`: a Gaussian error whose variance follows the shape the fusion gives the 1σ. The
// draw depends only on (seed, predictor, gap), so the leave-out copy sees the same law.
class BridgeErrorPredictor final : public GapPredictor {
 public:
  BridgeErrorPredictor(const FrameMatrix& truth, double step_sd, std::uint64_t seed,
                       PredictorBits bit)
      : truth_(truth), step_sd_(step_sd), seed_(seed), bit_(bit) {}
  [[nodiscard]] PredictorBits bit() const override { return bit_; }
  [[nodiscard]] std::optional<GapPrediction> predict(const Gap& gap) const override {
    const Eigen::Index L = gap.length_frames;
    std::mt19937_64 rng(seed_ * 1000003ULL + static_cast<std::uint64_t>(bit_) * 7919ULL +
                        static_cast<std::uint64_t>(gap.start_frame * 131 + gap.marker));
    std::normal_distribution<double> step(0.0, step_sd_);
    GapPrediction p;
    p.positions = truth_.block(gap.start_frame, 3 * gap.marker, L, 3);
    for (int axis = 0; axis < 3; ++axis) {
      Vector walk(L + 1);
      double w = 0.0;
      for (Eigen::Index i = 0; i <= L; ++i) walk(i) = (w += step(rng));
      for (Eigen::Index i = 0; i < L; ++i) {
        const double a = static_cast<double>(i + 1) / static_cast<double>(L + 1);
        p.positions(i, axis) += walk(i) - a * walk(L);
      }
    }
    p.variance = Vector::Constant(L, step_sd_ * step_sd_ * static_cast<double>(L) / 6.0);
    return p;
  }

 private:
  const FrameMatrix& truth_;
  double step_sd_;
  std::uint64_t seed_;
  PredictorBits bit_;
};

// `count` predictors (1–3) with different step sds.
PredictorSet bridge_predictors(const FrameMatrix& truth, std::uint64_t seed, int count) {
  PredictorSet set;
  set.push_back(std::make_unique<BridgeErrorPredictor>(truth, 0.2, seed, predictor_exemplar));
  if (count > 1) {
    set.push_back(std::make_unique<BridgeErrorPredictor>(truth, 0.3, seed, predictor_subspace));
  }
  if (count > 2) {
    set.push_back(std::make_unique<BridgeErrorPredictor>(truth, 0.5, seed, predictor_relational));
  }
  return set;
}

struct Coverage {
  double within_1sd = 0.0;
  double within_2sd = 0.0;
};

// Per-axis coverage of the fused 1σ over many seeded gaps (each with its own pseudo gaps).
Coverage bridge_coverage(const FusionOptions& options, bool shortened, int predictors) {
  long coordinates = 0;
  long within_1sd = 0;
  long within_2sd = 0;
  for (std::uint64_t seed = 1; seed <= 150; ++seed) {
    const Eigen::Index T = shortened ? 140 : 900;
    const FrameMatrix truth = testing::low_rank_motion(T, 5, 3, 0.0, static_cast<unsigned>(seed));
    FrameMatrix y = truth;
    const Eigen::Index L = shortened ? 60 : 30 + static_cast<Eigen::Index>(seed % 5) * 10;
    const Gap gap{static_cast<Eigen::Index>(seed % 5), shortened ? 40 : 400, L};
    testing::punch_gap(y, gap.marker, gap.start_frame, gap.length_frames);
    const LeaveOutPlan plan = plan_leave_out(y, {gap}, options);
    if (plan.pseudo[0].empty()) continue;
    const std::optional<FusedGap> fused =
        fuse_gap(gap, plan.pseudo[0], y, bridge_predictors(truth, seed, predictors),
                 bridge_predictors(truth, seed, predictors), options);
    if (!fused) continue;
    EXPECT_EQ(fused->shortened, shortened) << "seed " << seed;
    const GapPositions error =
        fused->positions - truth.block(gap.start_frame, 3 * gap.marker, L, 3);
    for (Eigen::Index i = 0; i < L; ++i) {
      for (int axis = 0; axis < 3; ++axis) {
        const double e = std::abs(error(i, axis));
        ++coordinates;
        within_1sd += e <= fused->sd(i) ? 1 : 0;
        within_2sd += e <= 2.0 * fused->sd(i) ? 1 : 0;
      }
    }
  }
  EXPECT_GT(coordinates, 3000);
  const double n = static_cast<double>(std::max(coordinates, 1L));
  return {static_cast<double>(within_1sd) / n, static_cast<double>(within_2sd) / n};
}

// Property: with Gaussian errors of the shape the fusion assumes, the measured-and-raised 1σ
// (sd_scale 1: the default 0.9 is the compromise for the heavier-tailed errors of real
// recordings, measured on held-out trials) covers 68 ± 5 % and 95 ± 5 % of the coordinates over
// many seeds, with one predictor (measured only), two (raised by their disagreement) or three
// (and the three-cornered hat in the evidence).
TEST(SdCalibration, GaussianGapErrorsAreCoveredAt68And95) {
  FusionOptions options;
  options.sd_scale = 1.0;
  for (int predictors = 1; predictors <= 3; ++predictors) {
    const Coverage c = bridge_coverage(options, false, predictors);
    EXPECT_NEAR(c.within_1sd, 0.68, 0.05) << predictors << " predictors";
    EXPECT_NEAR(c.within_2sd, 0.95, 0.05) << predictors << " predictors";
  }
  // The default scale stays within the same tolerance on Gaussian errors.
  const Coverage d = bridge_coverage(FusionOptions{}, false, 3);
  EXPECT_NEAR(d.within_1sd, 0.68, 0.05);
  EXPECT_NEAR(d.within_2sd, 0.95, 0.05);
}

// Property: on shortened pseudo gaps (a 60-frame gap in a 140-frame trial) a Brownian bridge's
// mean variance grows like its length, so with the exponent 1 the 1σ of a single predictor is
// covered as on full-length pseudo gaps, and with the exponent 0 it is too narrow (the fitted
// exponents are below 1 for the relational and nearest-pose fills, whose real errors grow more
// slowly than a bridge's).
TEST(SdCalibration, ShortenedPseudoGapsScaleByTheLengthExponent) {
  FusionOptions options;
  options.sd_scale = 1.0;
  options.sd_length_exponent = {{predictor_exemplar, 1.0}};
  const Coverage bridge = bridge_coverage(options, true, 1);
  EXPECT_NEAR(bridge.within_1sd, 0.68, 0.05);
  EXPECT_NEAR(bridge.within_2sd, 0.95, 0.05);
  options.sd_length_exponent = {{predictor_exemplar, 0.0}};
  const Coverage flat = bridge_coverage(options, true, 1);
  EXPECT_LT(flat.within_1sd, bridge.within_1sd - 0.1);
  EXPECT_LT(flat.within_2sd, bridge.within_2sd - 0.05);
}

// The truth plus `offset` in every coordinate, with its own variance `spread`.
class OffsetPredictor final : public GapPredictor {
 public:
  OffsetPredictor(const FrameMatrix& truth, double offset, double spread, PredictorBits bit)
      : truth_(truth), offset_(offset), spread_(spread), bit_(bit) {}
  [[nodiscard]] PredictorBits bit() const override { return bit_; }
  [[nodiscard]] std::optional<GapPrediction> predict(const Gap& gap) const override {
    GapPrediction p;
    p.positions = truth_.block(gap.start_frame, 3 * gap.marker, gap.length_frames, 3);
    p.positions.array() += offset_;
    p.variance = Vector::Constant(gap.length_frames, spread_);
    return p;
  }

 private:
  const FrameMatrix& truth_;
  double offset_;
  double spread_;
  PredictorBits bit_;
};

// Law: with no pseudo gap the prior order's choice (the exemplar) reports 1σ² =
// prior_disagreement_factor × its squared distance from the nearest other predictor, never
// below its own spread, and prior_sd_scale² × its spread when nothing else serves.
TEST(SdCalibration, NoPseudoGapSdFollowsTheNearestDisagreement) {
  const FrameMatrix truth = testing::low_rank_motion(200, 4, 2, 0.0, 3);
  const Gap gap{1, 50, 40};
  const FusionOptions options;
  const auto sd_rms = [&](const FusedGap& f) {
    return std::sqrt(f.sd.squaredNorm() / static_cast<double>(f.sd.size()));
  };
  for (double c : {0.0, 1.0, 10.0}) {
    PredictorSet set;
    set.push_back(std::make_unique<OffsetPredictor>(truth, 0.0, 0.04, predictor_exemplar));
    set.push_back(std::make_unique<OffsetPredictor>(truth, c, 1.0, predictor_relational));
    set.push_back(std::make_unique<OffsetPredictor>(truth, 3.0 * c, 1.0, predictor_subspace));
    const std::optional<FusedGap> f = fuse_gap(gap, {}, truth, set, set, options);
    ASSERT_TRUE(f.has_value());
    EXPECT_EQ(f->predictors, predictor_exemplar);
    const double expected = std::sqrt(std::max(options.prior_disagreement_factor * c * c, 0.04));
    EXPECT_NEAR(sd_rms(*f), expected, 1e-9) << "c " << c;
  }
  PredictorSet alone;
  alone.push_back(std::make_unique<OffsetPredictor>(truth, 0.0, 0.04, predictor_exemplar));
  const std::optional<FusedGap> f = fuse_gap(gap, {}, truth, alone, alone, options);
  ASSERT_TRUE(f.has_value());
  EXPECT_NEAR(sd_rms(*f), options.prior_sd_scale * 0.2, 1e-9);
}

FrameMatrix bundled_trial(const char* name) {
  const std::filesystem::path path = std::filesystem::path(MARKERFILL_TEST_DATA_DIR) / name;
  formats::Result<formats::Trial> trial = formats::read_trial(path.string());
  if (!trial) return {};
  const double mm = formats::millimetres_per_unit(trial.value().units).value_or(1.0);
  return trial.value().positions * mm;
}

// Law: the sd calibration never changes which predictor fills a gap nor a filled position (bit
// for bit), on a bundled recording with its real gaps plus simulated ones of 0.2–12 s (the
// longest leave no room for a full-length pseudo gap: shortened evidence).
TEST(SdCalibration, PointEstimatesDoNotDependOnTheSdCalibration) {
  FrameMatrix frames = bundled_trial("ktk_derrick_tennis-serve-nan.c3d");  // 50 Hz
  ASSERT_GT(frames.rows(), 1000);
  const Eigen::Index N = frames.cols() / 3;
  const Eigen::Index plan[][3] = {{3, 100, 10},  {7, 200, 25},   {11, 330, 50}, {15, 500, 100},
                                  {20, 80, 400}, {25, 300, 600}, {30, 640, 30}};
  for (const auto& g : plan) testing::punch_gap(frames, g[0] % N, g[1], g[2]);
  FillOptions defaults;
  FillOptions other = defaults;
  other.fusion.sd_scale = 2.5;
  other.fusion.sd_length_exponent = {{predictor_subspace, 3.0}, {predictor_relational, 3.0}};
  other.fusion.prior_disagreement_factor = 7.0;
  other.fusion.prior_sd_scale = 11.0;
  FillReport report;
  const FillResult a = fill_offline(frames, defaults, &report);
  const FillResult b = fill_offline(frames, other);
  EXPECT_GT(report.fused_gaps, 5);
  ASSERT_EQ(a.positions.rows(), b.positions.rows());
  EXPECT_EQ(a.states, b.states);
  EXPECT_EQ(a.predictors, b.predictors);
  long differing_sd = 0;
  for (Eigen::Index t = 0; t < a.positions.rows(); ++t) {
    for (Eigen::Index c = 0; c < a.positions.cols(); ++c) {
      const double x = a.positions(t, c);
      const double z = b.positions(t, c);
      ASSERT_TRUE((std::isnan(x) && std::isnan(z)) || x == z) << "frame " << t << " col " << c;
    }
    for (Eigen::Index k = 0; k < N; ++k) {
      differing_sd += std::isfinite(a.sd(t, k)) && a.sd(t, k) != b.sd(t, k) ? 1 : 0;
    }
  }
  EXPECT_GT(differing_sd, 0);  // the options did reach the sd
}

}  // namespace
}  // namespace markerfill::engine
