#include "markerfill/formats/trial.hpp"

#include <gtest/gtest.h>

#include <limits>

namespace markerfill::formats {
namespace {

Trial two_markers(std::ptrdiff_t frames) {
  Trial trial;
  trial.labels = {"A", "B"};
  trial.positions = engine::FrameMatrix::Constant(frames, 6, 1.0);
  return trial;
}

TEST(MillimetresPerUnit, KnowsTheUsualSpellings) {
  EXPECT_EQ(millimetres_per_unit("mm"), 1.0);
  EXPECT_EQ(millimetres_per_unit(" Millimetres "), 1.0);
  EXPECT_EQ(millimetres_per_unit("cm"), 10.0);
  EXPECT_EQ(millimetres_per_unit("M"), 1000.0);
  EXPECT_EQ(millimetres_per_unit("meters"), 1000.0);
  EXPECT_FALSE(millimetres_per_unit("").has_value());
  EXPECT_FALSE(millimetres_per_unit("inch").has_value());
}

TEST(ShapeProblem, AcceptsAConsistentTrial) {
  Trial trial = two_markers(4);
  EXPECT_TRUE(check_shape(trial));
  trial.states.assign(8, engine::SampleState::observed);
  trial.sd = engine::FrameMatrix::Zero(4, 2);
  trial.residuals = engine::FrameMatrix::Zero(4, 2);
  trial.descriptions = {"a", "b"};
  EXPECT_TRUE(check_shape(trial));
  EXPECT_TRUE(check_shape(Trial{}));
}

TEST(ShapeProblem, NamesEachMismatch) {
  Trial columns = two_markers(3);
  columns.labels.push_back("C");
  EXPECT_FALSE(check_shape(columns));

  Trial states = two_markers(3);
  states.states.assign(5, engine::SampleState::filled);
  ASSERT_FALSE(check_shape(states));
  EXPECT_NE(check_shape(states).error().message.find("states"), std::string::npos);

  Trial sd = two_markers(3);
  sd.sd = engine::FrameMatrix::Zero(3, 3);
  ASSERT_FALSE(check_shape(sd));
  EXPECT_NE(check_shape(sd).error().message.find("sd"), std::string::npos);

  Trial residuals = two_markers(3);
  residuals.residuals = engine::FrameMatrix::Zero(2, 2);
  ASSERT_FALSE(check_shape(residuals));
  EXPECT_NE(check_shape(residuals).error().message.find("residuals"), std::string::npos);

  Trial descriptions = two_markers(3);
  descriptions.descriptions = {"only one"};
  EXPECT_FALSE(check_shape(descriptions));
}

TEST(MissingSampleCount, CountsSamplesWithAnyNonFiniteCoordinate) {
  Trial trial = two_markers(3);
  EXPECT_EQ(missing_sample_count(trial), 0);
  trial.positions(0, 0) = std::numeric_limits<double>::quiet_NaN();  // marker A, frame 0
  trial.positions(0, 2) = std::numeric_limits<double>::quiet_NaN();  // same sample again
  trial.positions(2, 4) = std::numeric_limits<double>::infinity();   // marker B, frame 2
  EXPECT_EQ(missing_sample_count(trial), 2);
}

TEST(StatesFromResiduals, ResidualZeroIsFilled) {
  Trial trial;
  trial.labels = {"A", "B"};
  trial.positions = engine::FrameMatrix::Ones(3, 6);
  trial.positions(2, 3) = std::nan("");
  trial.residuals = engine::FrameMatrix::Ones(3, 2);
  trial.residuals(1, 0) = 0.0;
  trial.residuals(2, 1) = std::nan("");
  using engine::SampleState;
  EXPECT_EQ(states_from_residuals(trial),
            (std::vector<SampleState>{SampleState::observed, SampleState::observed,
                                      SampleState::filled, SampleState::observed,
                                      SampleState::observed, SampleState::missing}));
  // No information when no valid sample has a residual other than 0, or states exist.
  trial.residuals.setZero();
  EXPECT_TRUE(states_from_residuals(trial).empty());
  trial.residuals(0, 0) = 1.0;
  trial.states.assign(6, SampleState::observed);
  EXPECT_TRUE(states_from_residuals(trial).empty());
}

}  // namespace
}  // namespace markerfill::formats
