#include "markerfill/engine/causal_exemplar.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <memory>
#include <vector>

#include "synthetic.hpp"

namespace markerfill::engine {
namespace {

// What a stream of `y` gives, frame by frame: the exemplar's samples per frame and the gaps it
// reported closed.
struct StreamRun {
  std::vector<std::vector<ExemplarSample>> samples;
  std::vector<ExemplarGapClose> closed;
  std::vector<Eigen::Index> library_size;
  std::vector<Eigen::Vector3d> relational;  // the causal relational fill of marker `probe`
};

StreamRun stream(const FrameMatrix& y, CausalExemplarOptions options = {},
                 Eigen::Index probe = -1) {
  const Eigen::Index N = y.cols() / 3;
  CausalRelational relational(N);
  CausalExemplar exemplar(N, options);
  StreamRun run;
  for (Eigen::Index t = 0; t < y.rows(); ++t) {
    const auto frame = std::make_shared<const Vector>(y.row(t).transpose());
    relational.observe(frame);
    run.samples.emplace_back();
    exemplar.observe(frame, relational, run.samples.back(), run.closed);
    run.library_size.push_back(exemplar.library_size());
    Eigen::Vector3d r = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
    if (probe >= 0 && !marker_observed(y, t, probe)) {
      double variance = 0.0;
      std::uint8_t bits = 0;
      std::int64_t age = 0;
      Eigen::Vector3d p;
      if (relational.estimate_forward(probe, *frame, p, variance, bits, age)) r = p;
    }
    run.relational.push_back(r);
  }
  return run;
}

const ExemplarSample* sample_of(const std::vector<ExemplarSample>& samples, Eigen::Index marker) {
  for (const ExemplarSample& s : samples) {
    if (s.marker == marker) return &s;
  }
  return nullptr;
}

// A limb marker with no rigid neighbour, hidden for a whole joint cycle late in a stream: the
// causal relational fill carries it with the wrong segment, the nearest poses of the earlier
// cycles find it. Over seeds, with 0.5 mm of marker noise.
TEST(CausalExemplar, FindsTheSamePoseInEarlierCycles) {
  for (unsigned seed = 1; seed <= 5; ++seed) {
    const FrameMatrix truth = testing::articulated(1600, 120.0, seed, 0.5);
    FrameMatrix y = truth;
    const Eigen::Index start = 1300 + 20 * seed;
    testing::punch_gap(y, 4, start, 120);
    const StreamRun run = stream(y, {}, 4);
    double exemplar_error = 0.0;
    double relational_error = 0.0;
    int served = 0;
    for (Eigen::Index t = start; t < start + 120; ++t) {
      const ExemplarSample* s = sample_of(run.samples[static_cast<std::size_t>(t)], 4);
      // The library is prepared within a budget per frame: the first frames may be unserved.
      if (t >= start + 8) {
        EXPECT_NE(s, nullptr) << "seed " << seed << " frame " << t;
      }
      if (s == nullptr) continue;
      const Eigen::Vector3d truth_t = truth.row(t).segment<3>(12).transpose();
      exemplar_error += (s->position - truth_t).norm();
      relational_error += (run.relational[static_cast<std::size_t>(t)] - truth_t).norm();
      EXPECT_TRUE(std::isfinite(s->variance) && s->variance >= 0.0);
      EXPECT_NEAR(s->rotation.determinant(), 1.0, 1e-9);
      ++served;
    }
    exemplar_error /= served;
    relational_error /= served;
    EXPECT_LT(exemplar_error, 0.25 * relational_error)
        << "seed " << seed << ": exemplar " << exemplar_error << " mm, relational "
        << relational_error << " mm";
    EXPECT_LT(exemplar_error, 10.0) << "seed " << seed;
    // The gap's close is reported with its frames and the offsets at both ends.
    ASSERT_EQ(run.closed.size(), 1u) << "seed " << seed;
    EXPECT_EQ(run.closed[0].marker, 4);
    EXPECT_EQ(run.closed[0].start, start);
    EXPECT_EQ(run.closed[0].end, start + 120);
    EXPECT_LT(run.closed[0].after.norm(), 20.0);
  }
}

// Law: causal. A sample of frame t depends on frames 0..t only: two streams equal up to t and
// different after give the same samples up to t, bit for bit.
TEST(CausalExemplar, IsCausalAndDeterministic) {
  for (unsigned seed = 1; seed <= 3; ++seed) {
    FrameMatrix a = testing::articulated(900, 90.0, seed, 0.5);
    testing::punch_gap(a, 4, 600, 80);
    testing::punch_gap(a, 6, 650, 60);
    FrameMatrix b = a;
    const Eigen::Index cut = 640;
    b.bottomRows(b.rows() - cut) =
        testing::articulated(900, 70.0, seed + 10, 0.5).bottomRows(b.rows() - cut);
    CausalExemplarOptions options;
    options.min_stream_frames = 0;
    const StreamRun ra = stream(a, options);
    const StreamRun rb = stream(b, options);
    const StreamRun again = stream(a, options);
    ASSERT_FALSE(ra.samples[620].empty());
    for (Eigen::Index t = 0; t < a.rows(); ++t) {
      const auto ts = static_cast<std::size_t>(t);
      ASSERT_EQ(ra.samples[ts].size(), again.samples[ts].size());
      for (std::size_t i = 0; i < ra.samples[ts].size(); ++i) {
        EXPECT_EQ(ra.samples[ts][i].position, again.samples[ts][i].position);
      }
      if (t >= cut) continue;
      ASSERT_EQ(ra.samples[ts].size(), rb.samples[ts].size()) << "frame " << t;
      for (std::size_t i = 0; i < ra.samples[ts].size(); ++i) {
        EXPECT_EQ(ra.samples[ts][i].marker, rb.samples[ts][i].marker);
        EXPECT_EQ(ra.samples[ts][i].position, rb.samples[ts][i].position) << "frame " << t;
      }
    }
  }
}

// The library stays within its bound however long the stream, spanning the whole session
// (thinned, not a window); early in a stream (too small a library) no gap is served.
TEST(CausalExemplar, LibraryIsBoundedAndEarlyGapsAreNotServed) {
  CausalExemplarOptions options;
  options.library_frames = 200;
  options.min_library_rows = 100;
  options.min_stream_frames = 0;
  FrameMatrix y = testing::articulated(3000, 100.0, 3, 0.5);
  testing::punch_gap(y, 4, 60, 30);    // library of < 60 frames: not served
  testing::punch_gap(y, 4, 2500, 30);  // served
  const StreamRun run = stream(y, options);
  for (Eigen::Index t = 0; t < y.rows(); ++t) {
    EXPECT_LE(run.library_size[static_cast<std::size_t>(t)], 200);
  }
  EXPECT_GE(run.library_size.back(), 100);
  for (Eigen::Index t = 60; t < 90; ++t) {
    EXPECT_EQ(sample_of(run.samples[static_cast<std::size_t>(t)], 4), nullptr);
  }
  for (Eigen::Index t = 2505; t < 2530; ++t) {  // rows are prepared over the first frames
    EXPECT_NE(sample_of(run.samples[static_cast<std::size_t>(t)], 4), nullptr);
  }
}

// Rationed estimates (one nearest-pose query per frame for three missing markers): every
// missing marker is still served on every frame once it has been estimated once, and the
// rationed stream stays close to the unrationed one.
TEST(CausalExemplar, RationedEstimatesServeEveryMissingMarker) {
  FrameMatrix truth = testing::articulated(1500, 100.0, 5, 0.5);
  FrameMatrix y = truth;
  for (Eigen::Index k : {4, 5, 8}) testing::punch_gap(y, k, 1200, 100);
  CausalExemplarOptions rationed;
  rationed.estimates_per_push = 1;
  const StreamRun full = stream(y);
  const StreamRun some = stream(y, rationed);
  double difference = 0.0;
  int n = 0;
  for (Eigen::Index t = 1220; t < 1300; ++t) {
    const auto ts = static_cast<std::size_t>(t);
    for (Eigen::Index k : {4, 5, 8}) {
      const ExemplarSample* a = sample_of(full.samples[ts], k);
      const ExemplarSample* b = sample_of(some.samples[ts], k);
      ASSERT_NE(a, nullptr);
      ASSERT_NE(b, nullptr) << "frame " << t << " marker " << k;
      difference += (a->position - b->position).norm();
      ++n;
    }
  }
  EXPECT_LT(difference / n, 5.0);
}

}  // namespace
}  // namespace markerfill::engine
