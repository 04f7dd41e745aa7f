#include "fill_command.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <new>
#include <thread>

#include "fill_limits.hpp"
#include "markerfill/formats/trial_io.hpp"
#include "trial_units.hpp"

namespace markerfill::clients {
namespace {

const std::filesystem::path tennis_nan =
    std::filesystem::path(MARKERFILL_TEST_DATA_DIR) / "ktk_derrick_tennis-serve-nan.c3d";

engine::FrameMatrix load_mm(const std::filesystem::path& path, double& rate_hz) {
  formats::Result<formats::Trial> read = formats::read_trial(path);
  EXPECT_TRUE(read.ok());
  if (!read) return {};
  const formats::Result<UnitScale> scale = unit_scale(*read, path.string());
  rate_hz = read->rate_hz;
  return read->positions * scale->mm_per_unit;
}

// --method picks the offline predictor set: subspace is the single-predictor fill, the default
// (fused) names what filled each sample and differs from it only on gap samples.
TEST(FillCommand, MethodSelectsThePredictors) {
  double rate_hz = 0.0;
  const engine::FrameMatrix frames = load_mm(tennis_nan, rate_hz);
  ASSERT_GT(frames.rows(), 0);
  FillArgs args;
  engine::ModelOptions model;
  ASSERT_TRUE(model_options_from(args, model));
  engine::FillReport report;
  const engine::FillResult fused = run_fill(frames, rate_hz, args, model, report, false);
  EXPECT_GT(report.fused_gaps, 0);
  args.method = "subspace";
  const engine::FillResult subspace = run_fill(frames, rate_hz, args, model, report, false);
  EXPECT_EQ(report.fused_gaps, 0);
  const engine::FillResult reference =
      engine::fill_offline(frames, engine::FillOptions::subspace());
  EXPECT_TRUE(((subspace.positions.array() == reference.positions.array()) ||
               (subspace.positions.array().isNaN() && reference.positions.array().isNaN()))
                  .all());

  ASSERT_EQ(fused.predictors.size(), fused.states.size());
  std::int64_t beyond_subspace = 0;  // samples filled by another predictor than the smoother
  for (std::size_t i = 0; i < fused.states.size(); ++i) {
    const bool filled = fused.states[i] == engine::SampleState::filled ||
                        fused.states[i] == engine::SampleState::coasted;
    EXPECT_EQ(filled, fused.predictors[i] != engine::predictor_none) << i;
    beyond_subspace += (fused.predictors[i] & ~engine::predictor_subspace) != 0;
    if (fused.states[i] == engine::SampleState::observed) {
      const Eigen::Index t = static_cast<Eigen::Index>(i) / (frames.cols() / 3);
      const Eigen::Index k = static_cast<Eigen::Index>(i) % (frames.cols() / 3);
      EXPECT_EQ(fused.positions.row(t).segment<3>(3 * k), frames.row(t).segment<3>(3 * k));
    }
  }
  EXPECT_GT(beyond_subspace, 0);
}

// The CLI's (and the Python binding's) thread runner: a std::bad_alloc in one task is
// rethrown on the caller after the other tasks ran to the end (their threads joined).
TEST(FillCommand, ThreadTaskRunnerJoinsThenRethrowsBadAlloc) {
  std::atomic<int> finished{0};
  const std::vector<std::function<void()>> tasks = {
      [&]() {
        std::this_thread::sleep_for(std::chrono::milliseconds(30));
        ++finished;
      },
      []() { throw std::bad_alloc(); },
      [&]() {
        std::this_thread::sleep_for(std::chrono::milliseconds(30));
        ++finished;
      },
  };
  EXPECT_THROW(thread_task_runner()(tasks), std::bad_alloc);
  EXPECT_EQ(finished.load(), 2);
}

// The size estimate: the D² term of the model fits dominates wide trials, a pairwise fit costs
// more than a complete-frame one, and the cap refuses with one line naming the flag.
TEST(FillLimits, EstimateGrowsWithSizeAndThePairwiseFitCostsMore) {
  const double gib = 1024.0 * 1024.0 * 1024.0;
  // The trial: 3 000 markers x 40 frames (pairwise fit) needs more than 8 GB.
  EXPECT_GT(estimate_fill_bytes(40, 3000, true), 8e9);
  EXPECT_LT(estimate_fill_bytes(40, 3000, false), estimate_fill_bytes(40, 3000, true));
  EXPECT_LT(estimate_fill_bytes(1000, 50), estimate_fill_bytes(2000, 50));
  EXPECT_TRUE(check_fill_size(40, 3000, true, 0.0));  // 0 = no cap
  EXPECT_TRUE(check_fill_size(1000, 50, true, default_fill_max_memory_gib));
  const auto refused = check_fill_size(40, 3000, true, default_fill_max_memory_gib);
  ASSERT_FALSE(refused);
  EXPECT_NE(refused.error().message.find("--max-memory-gib"), std::string::npos);
  EXPECT_EQ(refused.error().message.find('\n'), std::string::npos);
  EXPECT_GT(estimate_fill_bytes(40, 3000, true) / gib, default_fill_max_memory_gib);
}

// fit_uses_pairwise_moments decides as fit_subspace: complete frames when there are enough
// (over the markers seen often enough), pairwise moments otherwise or with --training all.
TEST(FillLimits, PairwiseFitIsDetectedAsTheEngineChoosesIt) {
  engine::FrameMatrix frames = engine::FrameMatrix::Constant(100, 6, 1.0);
  engine::ModelOptions options;
  EXPECT_FALSE(fit_uses_pairwise_moments(frames, options));
  options.training = engine::TrainingFrames::all_frames;
  EXPECT_TRUE(fit_uses_pairwise_moments(frames, options));
  options = engine::ModelOptions{};
  // Marker 1 missing in 80 of 100 frames: 20 complete frames, fewer than 30.
  frames.block(0, 3, 80, 3).setConstant(std::nan(""));
  EXPECT_TRUE(fit_uses_pairwise_moments(frames, options));
  options.training = engine::TrainingFrames::complete_only;
  EXPECT_FALSE(fit_uses_pairwise_moments(frames, options));
  // A marker never seen does not make every frame incomplete.
  options = engine::ModelOptions{};
  frames.block(0, 3, 100, 3).setConstant(std::nan(""));
  EXPECT_FALSE(fit_uses_pairwise_moments(frames, options));
}

}  // namespace
}  // namespace markerfill::clients
