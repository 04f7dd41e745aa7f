#include "fill_command.hpp"

#include <gtest/gtest.h>

#include <filesystem>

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
  std::int64_t relational = 0;
  for (std::size_t i = 0; i < fused.states.size(); ++i) {
    const bool filled = fused.states[i] == engine::SampleState::filled ||
                        fused.states[i] == engine::SampleState::coasted;
    EXPECT_EQ(filled, fused.predictors[i] != engine::predictor_none) << i;
    relational += (fused.predictors[i] & engine::predictor_relational) != 0;
    if (fused.states[i] == engine::SampleState::observed) {
      const Eigen::Index t = static_cast<Eigen::Index>(i) / (frames.cols() / 3);
      const Eigen::Index k = static_cast<Eigen::Index>(i) % (frames.cols() / 3);
      EXPECT_EQ(fused.positions.row(t).segment<3>(3 * k), frames.row(t).segment<3>(3 * k));
    }
  }
  EXPECT_GT(relational, 0);
}

}  // namespace
}  // namespace markerfill::clients
