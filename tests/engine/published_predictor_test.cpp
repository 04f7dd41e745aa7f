// The published method as a candidate of gaps without leave-out evidence
// (FusionOptions::prior_order, docs/accuracy-fusion.md "Short trials").
#include "markerfill/engine/published_predictor.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "markerfill/engine/gap_fusion.hpp"
#include "markerfill/engine/offline_filler.hpp"
#include "markerfill/engine/task_runner.hpp"
#include "markerfill/formats/trial_io.hpp"
#include "synthetic.hpp"

namespace markerfill::engine {
namespace {

// The truth plus a fixed offset in every coordinate, for any gap.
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

FrameMatrix bundled_trial(const char* name) {
  const std::filesystem::path path = std::filesystem::path(MARKERFILL_TEST_DATA_DIR) / name;
  formats::Result<formats::Trial> trial = formats::read_trial(path.string());
  if (!trial) return {};
  const double mm = formats::millimetres_per_unit(trial.value().units).value_or(1.0);
  return trial.value().positions * mm;
}

// The predictor gives the published fill's own samples, and runs it only when first asked.
TEST(PublishedPredictor, PredictsThePublishedFillOnFirstUse) {
  const FrameMatrix truth = testing::low_rank_motion(400, 8, 3, 0.2, 5);
  FrameMatrix y = truth;
  const Gap gap{2, 150, 60};
  testing::punch_gap(y, gap.marker, gap.start_frame, gap.length_frames);
  const PublishedPredictor published(y, OutputOptions{});
  EXPECT_FALSE(published.ran());
  const std::optional<GapPrediction> p = published.predict(gap);
  EXPECT_TRUE(published.ran());
  ASSERT_TRUE(p.has_value());
  const FillResult reference = fill_offline(y, FillOptions::published());
  for (Eigen::Index i = 0; i < gap.length_frames; ++i) {
    for (int axis = 0; axis < 3; ++axis) {
      EXPECT_EQ(p->positions(i, axis),
                reference.positions(gap.start_frame + i, 3 * gap.marker + axis));
    }
    const double sd = reference.sd(gap.start_frame + i, gap.marker);
    EXPECT_EQ(p->variance(i), sd * sd);
  }
  // An observed stretch is no gap of the published fill.
  EXPECT_FALSE(published.predict(Gap{3, 150, 60}).has_value());
}

// Law: without leave-out evidence the published method is asked only when the exemplar cannot
// serve the gap; then it fills the gap ahead of the relational fill and our smoother.
TEST(PublishedPredictor, FillsGapsWithoutEvidenceThatTheExemplarCannotServe) {
  const FrameMatrix truth = testing::low_rank_motion(300, 6, 3, 0.2, 7);
  FrameMatrix y = truth;
  const Gap gap{1, 100, 80};
  testing::punch_gap(y, gap.marker, gap.start_frame, gap.length_frames);
  const FusionOptions options;
  {
    PredictorSet set;
    set.push_back(std::make_unique<OffsetPredictor>(truth, 5.0, predictor_subspace));
    set.push_back(std::make_unique<OffsetPredictor>(truth, 2.0, predictor_relational));
    set.push_back(std::make_unique<OffsetPredictor>(truth, 1.0, predictor_exemplar));
    const PublishedPredictor published(y, OutputOptions{});
    const std::optional<FusedGap> f = fuse_gap(gap, {}, truth, set, set, options, &published);
    ASSERT_TRUE(f.has_value());
    EXPECT_EQ(f->predictors, predictor_exemplar);
    EXPECT_FALSE(published.ran());
  }
  PredictorSet set;
  set.push_back(std::make_unique<OffsetPredictor>(truth, 5.0, predictor_subspace));
  set.push_back(std::make_unique<OffsetPredictor>(truth, 2.0, predictor_relational));
  const PublishedPredictor published(y, OutputOptions{});
  const std::optional<FusedGap> f = fuse_gap(gap, {}, truth, set, set, options, &published);
  ASSERT_TRUE(f.has_value());
  EXPECT_TRUE(published.ran());
  EXPECT_EQ(f->predictors, predictor_subspace);
  const std::optional<GapPrediction> p = published.predict(gap);
  ASSERT_TRUE(p.has_value());
  EXPECT_EQ(f->positions, p->positions);
  // Its 1σ² follows the prior path's law: 0.3 × the squared distance to the nearest other
  // predictor (the relational fill), at least its own spread.
  const double nearest = (p->positions - (set[1]->predict(gap)->positions)).squaredNorm() /
                         (3.0 * static_cast<double>(gap.length_frames));
  const double expected =
      std::sqrt(std::max(options.prior_disagreement_factor * nearest, p->variance.mean()));
  EXPECT_NEAR(std::sqrt(f->sd.squaredNorm() / static_cast<double>(f->sd.size())), expected,
              1e-9 * expected);
  // Proxy evidence (the gap's frames hidden on other markers) decides between the two: asked
  // only where the published method is the choice and the relational fill serves.
  int asked = 0;
  const ProxyEvidence relational_wins = [&](const Gap&) {
    ++asked;
    return std::optional<ProxyErrors>(ProxyErrors{4.0, 1.0, 2});
  };
  const ProxyEvidence published_wins = [&](const Gap&) {
    ++asked;
    return std::optional<ProxyErrors>(ProxyErrors{1.0, 4.0, 2});
  };
  const std::optional<FusedGap> by_relational =
      fuse_gap(gap, {}, truth, set, set, options, &published, &relational_wins);
  ASSERT_TRUE(by_relational.has_value());
  EXPECT_EQ(by_relational->predictors, predictor_relational);
  const std::optional<FusedGap> by_published =
      fuse_gap(gap, {}, truth, set, set, options, &published, &published_wins);
  ASSERT_TRUE(by_published.has_value());
  EXPECT_EQ(by_published->predictors, predictor_subspace);
  EXPECT_EQ(by_published->positions, p->positions);
  EXPECT_EQ(asked, 2);
  PredictorSet with_exemplar;
  with_exemplar.push_back(std::make_unique<OffsetPredictor>(truth, 2.0, predictor_relational));
  with_exemplar.push_back(std::make_unique<OffsetPredictor>(truth, 1.0, predictor_exemplar));
  fuse_gap(gap, {}, truth, with_exemplar, with_exemplar, options, &published, &relational_wins);
  EXPECT_EQ(asked, 2);
  // Without the published method in the order, the relational fill is next.
  FusionOptions without = options;
  std::erase(without.prior_order, PriorCandidate::published);
  const std::optional<FusedGap> r = fuse_gap(gap, {}, truth, set, set, without, &published);
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->predictors, predictor_relational);
}

// A 2 s gap in a 2.2 s recording (tennis serve, 50 Hz: 10 frames of the marker left, too few
// for any pseudo gap or the exemplar's library). The default fill is the published method's, bit
// for bit, on the gap; with proxy evidence, each gap is the published method's or the relational
// fill's, never a mix.
TEST(PublishedPredictor, ShortTrialGapIsFilledByThePublishedMethodOrTheRelationalFill) {
  const FrameMatrix whole = bundled_trial("ktk_derrick_tennis-serve.c3d");
  ASSERT_GT(whole.rows(), 110);
  const Eigen::Index N = whole.cols() / 3;
  int checked = 0;
  for (Eigen::Index marker : {Eigen::Index{3}, Eigen::Index{25}}) {
    FrameMatrix y = whole.topRows(110);
    if (marker >= N) continue;
    testing::punch_gap(y, marker, 5, 100);
    const FillResult ours = fill_offline(y, FillOptions{});
    const FillResult published = fill_offline(y, FillOptions::published());
    // Without the published method in the order the relational fill takes the gap.
    FillOptions without;
    std::erase(without.fusion.prior_order, PriorCandidate::published);
    const FillResult relational = fill_offline(y, without);
    FillOptions with_proxies;
    with_proxies.fusion.proxy_markers = 8;
    const FillResult by_proxy = fill_offline(y, with_proxies);
    const std::size_t middle = static_cast<std::size_t>(50 * N + marker);
    EXPECT_EQ(relational.predictors[middle], predictor_relational);
    const FillResult& expected =
        by_proxy.predictors[middle] == predictor_relational ? relational : published;
    for (Eigen::Index t = 5; t < 105; ++t) {
      const std::size_t at = static_cast<std::size_t>(t * N + marker);
      ASSERT_EQ(ours.predictors[at], predictor_subspace) << "marker " << marker;
      ASSERT_EQ(published.states[at], SampleState::filled);
      for (int axis = 0; axis < 3; ++axis) {
        const Eigen::Index c = 3 * marker + axis;
        ASSERT_EQ(ours.positions(t, c), published.positions(t, c))
            << "marker " << marker << " frame " << t;
        ASSERT_EQ(by_proxy.positions(t, c), expected.positions(t, c))
            << "marker " << marker << " frame " << t;
      }
      ASSERT_TRUE(std::isfinite(ours.sd(t, marker)));
    }
    ++checked;
  }
  EXPECT_EQ(checked, 2);
}

// Gaps fused on threads that reach the published method together share its one run (built on
// first use under std::call_once): the threaded fill equals the serial one bit for bit.
TEST(PublishedPredictor, ThreadedFillEqualsTheSerialOne) {
  const FrameMatrix whole = bundled_trial("ktk_derrick_tennis-serve.c3d");
  ASSERT_GT(whole.rows(), 110);
  FrameMatrix y = whole.topRows(110);
  for (Eigen::Index marker : {Eigen::Index{3}, Eigen::Index{12}, Eigen::Index{25}}) {
    testing::punch_gap(y, marker, 5, 100);
  }
  const FillResult serial = fill_offline(y, FillOptions{});
  FillOptions threaded;
  threaded.run_tasks = run_on_threads;
  const FillResult parallel = fill_offline(y, threaded);
  EXPECT_EQ(serial.predictors, parallel.predictors);
  EXPECT_EQ(serial.states, parallel.states);
  for (Eigen::Index t = 0; t < y.rows(); ++t) {
    for (Eigen::Index c = 0; c < y.cols(); ++c) {
      const double a = serial.positions(t, c);
      const double b = parallel.positions(t, c);
      ASSERT_TRUE((std::isnan(a) && std::isnan(b)) || a == b) << "frame " << t << " col " << c;
    }
  }
  EXPECT_EQ(serial.predictors[static_cast<std::size_t>(50 * (y.cols() / 3) + 12)],
            predictor_subspace);
}

// On a rigid body the relational fill is exact; the published method (a subspace of 10 complete
// frames) is not. A 100-frame gap in a 110-frame trial has no pseudo gap and no exemplar
// library, so the proxies (when enabled) decide: the relational fill, within rounding of the
// truth.
TEST(PublishedPredictor, ProxyEvidenceChoosesTheRelationalFillOnARigidBody) {
  const FrameMatrix truth = testing::rigid_cluster(110, 6, 0, 3);
  FrameMatrix y = truth;
  const Gap gap{0, 5, 100};
  testing::punch_gap(y, gap.marker, gap.start_frame, gap.length_frames);
  const Eigen::Index N = y.cols() / 3;
  FillOptions with_proxies;
  with_proxies.fusion.proxy_markers = 8;
  const FillResult ours = fill_offline(y, with_proxies);
  const FillResult published = fill_offline(y, FillOptions::published());
  double ours_error = 0.0;
  double published_error = 0.0;
  for (Eigen::Index t = gap.start_frame; t < gap.end_frame(); ++t) {
    EXPECT_EQ(ours.predictors[static_cast<std::size_t>(t * N + gap.marker)], predictor_relational);
    const Eigen::Vector3d truth_t = truth.row(t).segment<3>(3 * gap.marker).transpose();
    ours_error =
        std::max(ours_error,
                 (ours.positions.row(t).segment<3>(3 * gap.marker).transpose() - truth_t).norm());
    published_error = std::max(
        published_error,
        (published.positions.row(t).segment<3>(3 * gap.marker).transpose() - truth_t).norm());
  }
  EXPECT_LT(ours_error, 1e-6);
  EXPECT_GT(published_error, 1e-3);
}

}  // namespace
}  // namespace markerfill::engine
