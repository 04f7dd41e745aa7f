#include "markerfill/engine/causal_relational.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>

#include "markerfill/engine/streaming_fill.hpp"
#include "synthetic.hpp"

namespace markerfill::engine {
namespace {

// A rigid body of `markers` points turned and moved by a random smooth motion, plus `loose`
// markers moving independently (random walks), noise free.
FrameMatrix rigid_cluster(Eigen::Index frames, Eigen::Index markers, Eigen::Index loose,
                          unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::Matrix3Xd body(3, markers);
  for (Eigen::Index k = 0; k < markers; ++k) {
    body.col(k) = Eigen::Vector3d(normal(rng), normal(rng), normal(rng)) * 100.0;
  }
  const Eigen::Vector3d w(normal(rng), normal(rng), normal(rng));
  FrameMatrix y(frames, 3 * (markers + loose));
  Eigen::Matrix3Xd walk = Eigen::Matrix3Xd::Random(3, loose) * 500.0;
  for (Eigen::Index t = 0; t < frames; ++t) {
    const double s = 0.02 * static_cast<double>(t);
    const Eigen::Matrix3d R = (Eigen::AngleAxisd(s * w.norm(), w.normalized()) *
                               Eigen::AngleAxisd(0.3 * std::sin(s), Eigen::Vector3d::UnitX()))
                                  .toRotationMatrix();
    const Eigen::Vector3d shift(300.0 * std::sin(0.7 * s), 200.0 * s, 50.0 * std::cos(s));
    for (Eigen::Index k = 0; k < markers; ++k) {
      y.row(t).segment<3>(3 * k) = (R * body.col(k) + shift).transpose();
    }
    for (Eigen::Index k = 0; k < loose; ++k) {
      walk.col(k) += Eigen::Vector3d(normal(rng), normal(rng), normal(rng)) * 20.0;
      y.row(t).segment(3 * (markers + k), 3) = walk.col(k).transpose();
    }
  }
  return y;
}

// Law: a marker of a rigid cluster moved rigidly is recovered exactly by the relational
// transfer, with independently moving markers present (the distance statistics must pick
// the cluster as neighbours).
TEST(CausalRelational, RigidClusterMovedRigidlyIsRecoveredExactlyByThePredictor) {
  for (unsigned seed = 1; seed <= 5; ++seed) {
    const FrameMatrix truth = rigid_cluster(200, 5, 3, seed);
    const Eigen::Index hidden = seed % 5;
    CausalRelational relational(8);
    for (Eigen::Index t = 0; t < truth.rows(); ++t) {
      Vector frame = truth.row(t).transpose();
      if (t >= 40) frame.segment(3 * hidden, 3).setConstant(std::nan(""));
      relational.observe(std::make_shared<const Vector>(frame));
      if (t < 40) continue;
      Eigen::Vector3d p;
      std::int64_t age = 0;
      ASSERT_TRUE(relational.predict(hidden, frame, p, age));
      EXPECT_EQ(age, t - 39);
      for (int a = 0; a < 3; ++a) EXPECT_NEAR(p(a), truth(t, 3 * hidden + a), 1e-6) << t;
    }
  }
}

// Law: the same through the stream, from the first frames on (no model), live and smoothed:
// the measured errors make the relational fill the clear winner over the held position.
TEST(CausalRelational, RigidClusterMovedRigidlyIsRecoveredExactlyByTheStream) {
  for (unsigned seed = 1; seed <= 5; ++seed) {
    const FrameMatrix truth = rigid_cluster(200, 6, 0, seed);
    FrameMatrix y = truth;
    const Eigen::Index hidden = seed % 6;
    testing::punch_gap(y, hidden, 20, 60);
    StreamingOptions options = streaming_defaults(120.0, 0.25);
    options.warmup_frames = 1000;  // no model: the causal fills alone
    StreamingFiller filler(y.cols(), options);
    std::vector<StreamFrame> smoothed;
    std::vector<StreamFrame> live;
    for (Eigen::Index t = 0; t < y.rows(); ++t)
      live.push_back(filler.push(y.row(t).transpose(), smoothed));
    filler.flush(smoothed);
    ASSERT_EQ(smoothed.size(), live.size());
    for (Eigen::Index t = 20; t < 80; ++t) {
      for (const std::vector<StreamFrame>* topic : {&live, &smoothed}) {
        const StreamFrame& f = (*topic)[static_cast<std::size_t>(t)];
        ASSERT_EQ(f.states[static_cast<std::size_t>(hidden)], SampleState::filled) << t;
        EXPECT_EQ(f.predictors[static_cast<std::size_t>(hidden)], predictor_relational) << t;
        for (int a = 0; a < 3; ++a) {
          EXPECT_NEAR(f.positions(3 * hidden + a), truth(t, 3 * hidden + a), 1e-6)
              << "seed " << seed << " t " << t;
        }
      }
    }
  }
}

// Law: causal — the live output for frames before t0 does not change when the input is cut
// at t0, nor the smoothed output for frames before t0 - lag. Cuts inside the gaps, with the
// frame where the gap closes just beyond the cut, check that the backward fill reads only
// frames within the lag.
TEST(CausalRelational, StreamNeverReadsAFutureFrame) {
  FrameMatrix y = testing::low_rank_motion(400, 8, 3, 1.0, 4);
  testing::punch_gap(y, 1, 150, 80);
  testing::punch_gap(y, 5, 250, 60);
  testing::punch_gap(y, 2, 10, 30);  // during the warm-up
  StreamingOptions options = streaming_defaults(120.0, 0.1);
  options.warmup_frames = 100;
  options.refit_interval_frames = 40;
  options.refit_delay_frames = 7;
  auto run = [&](Eigen::Index frames, std::vector<StreamFrame>& live,
                 std::vector<StreamFrame>& smoothed) {
    StreamingFiller filler(y.cols(), options);
    for (Eigen::Index t = 0; t < frames; ++t)
      live.push_back(filler.push(y.row(t).transpose(), smoothed));
  };
  std::vector<StreamFrame> full_live, full_smoothed;
  run(y.rows(), full_live, full_smoothed);
  for (const Eigen::Index cut : {Eigen::Index{30}, Eigen::Index{38}, Eigen::Index{160},
                                 Eigen::Index{229}, Eigen::Index{263}, Eigen::Index{309}}) {
    std::vector<StreamFrame> live, smoothed;
    run(cut, live, smoothed);
    ASSERT_EQ(static_cast<Eigen::Index>(live.size()), cut);
    for (std::size_t t = 0; t < live.size(); ++t) {
      ASSERT_EQ(live[t].positions.size(), full_live[t].positions.size());
      for (Eigen::Index i = 0; i < live[t].positions.size(); ++i) {
        const double a = live[t].positions(i);
        const double b = full_live[t].positions(i);
        ASSERT_TRUE((std::isnan(a) && std::isnan(b)) || a == b) << "cut " << cut << " frame " << t;
      }
    }
    ASSERT_EQ(static_cast<Eigen::Index>(smoothed.size()), cut - options.lag_frames);
    for (std::size_t t = 0; t < smoothed.size(); ++t) {
      for (Eigen::Index i = 0; i < smoothed[t].positions.size(); ++i) {
        const double a = smoothed[t].positions(i);
        const double b = full_smoothed[t].positions(i);
        ASSERT_TRUE((std::isnan(a) && std::isnan(b)) || a == b) << "cut " << cut << " frame " << t;
      }
    }
  }
}

// The pseudo-gap error grows with the age of the reference frame on markers that do not move
// rigidly together, and stays at rounding level on a rigid cluster.
TEST(CausalRelational, MeasuredErrorFollowsTheData) {
  const FrameMatrix rigid = rigid_cluster(600, 6, 0, 3);
  CausalRelational exact(6);
  for (Eigen::Index t = 0; t < rigid.rows(); ++t) {
    exact.observe(std::make_shared<const Vector>(rigid.row(t).transpose()));
  }
  EXPECT_LE(exact.error_variance(64), 0.0101);  // the floor (0.01 mm²): rounding level
  const FrameMatrix loose = rigid_cluster(600, 0, 6, 3);
  CausalRelational noisy(6);
  for (Eigen::Index t = 0; t < loose.rows(); ++t) {
    noisy.observe(std::make_shared<const Vector>(loose.row(t).transpose()));
  }
  EXPECT_GT(noisy.error_variance(64), 10.0 * noisy.error_variance(1));
  EXPECT_GT(noisy.error_variance(1), 1.0);
}

}  // namespace
}  // namespace markerfill::engine
