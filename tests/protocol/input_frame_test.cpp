#include "markerfill/protocol/input_frame.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "test_support.hpp"

namespace markerfill::protocol {
namespace {

constexpr double nan = std::numeric_limits<double>::quiet_NaN();
constexpr double inf = std::numeric_limits<double>::infinity();

FrameMessage producer_frame(std::vector<double> positions, std::vector<MarkerState> states) {
  FrameMessage frame;
  frame.stream = std::string("s");  // not operator=(const char*): GCC 12 -Wrestrict false positive
  frame.positions_mm = std::move(positions);
  frame.states = std::move(states);
  return frame;
}

TEST(PrepareInputFrame, DerivesStatesFromNanWhenAllUnset) {
  FrameMessage frame = producer_frame({1, 2, 3, nan, 5, 6, 7, inf, 9, 10, 11, 12},
                                      std::vector<MarkerState>(4, MarkerState::unset));
  ASSERT_FALSE(prepare_input_frame(frame).has_value());
  EXPECT_EQ(frame.states, (std::vector<MarkerState>{MarkerState::observed, MarkerState::missing,
                                                    MarkerState::missing, MarkerState::observed}));
  EXPECT_EQ(frame.positions_mm[0], 1.0);
  for (std::size_t i = 3; i < 9; ++i) EXPECT_TRUE(std::isnan(frame.positions_mm[i])) << i;
  EXPECT_EQ(frame.positions_mm[11], 12.0);
}

TEST(PrepareInputFrame, KeepsSourceFilledUnlessAPositionIsNotFinite) {
  FrameMessage frame = producer_frame(
      {1, 2, 3, 4, nan, 6, 7, 8, 9},
      {MarkerState::source_filled, MarkerState::source_filled, MarkerState::observed});
  ASSERT_FALSE(prepare_input_frame(frame).has_value());
  EXPECT_EQ(frame.states, (std::vector<MarkerState>{MarkerState::source_filled,
                                                    MarkerState::missing, MarkerState::observed}));
  EXPECT_EQ(frame.positions_mm[2], 3.0);
  EXPECT_TRUE(std::isnan(frame.positions_mm[3]));
}

TEST(PrepareInputFrame, KeepsExplicitStatesAndClearsMissingPositions) {
  FrameMessage frame =
      producer_frame({1, 2, 3, 4, 5, 6, nan, 8, 9},
                     {MarkerState::missing, MarkerState::observed, MarkerState::observed});
  ASSERT_FALSE(prepare_input_frame(frame).has_value());
  EXPECT_EQ(frame.states, (std::vector<MarkerState>{MarkerState::missing, MarkerState::observed,
                                                    MarkerState::missing}));
  EXPECT_TRUE(std::isnan(frame.positions_mm[0]) && std::isnan(frame.positions_mm[2]));
  EXPECT_EQ(frame.positions_mm[3], 4.0);
  EXPECT_TRUE(std::isnan(frame.positions_mm[7]));
}

TEST(PrepareInputFrame, ObservedIffFiniteOverRandomFrames) {
  for (std::uint64_t seed = 0; seed < 100; ++seed) {
    test::Rng rng(seed);
    const std::size_t markers = seed % 60;
    FrameMessage frame = producer_frame({}, std::vector<MarkerState>(markers, MarkerState::unset));
    for (std::size_t i = 0; i < 3 * markers; ++i)
      frame.positions_mm.push_back(test::random_position_mm(rng));
    if (seed % 2 == 1) {
      for (MarkerState& s : frame.states) {
        s = rng() % 2 ? MarkerState::observed : MarkerState::missing;
      }
    }
    const FrameMessage before = frame;
    ASSERT_FALSE(prepare_input_frame(frame).has_value());
    for (std::size_t m = 0; m < markers; ++m) {
      const double* p = &frame.positions_mm[3 * m];
      const bool finite = std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]);
      EXPECT_EQ(frame.states[m] == MarkerState::observed, finite);
      if (frame.states[m] == MarkerState::missing) {
        EXPECT_TRUE(std::isnan(p[0]) && std::isnan(p[1]) && std::isnan(p[2]));
      } else {
        EXPECT_EQ(std::memcmp(p, &before.positions_mm[3 * m], 3 * sizeof(double)), 0);
      }
      if (before.states[m] == MarkerState::missing) {
        EXPECT_EQ(frame.states[m], MarkerState::missing);
      }
    }
  }
}

TEST(PrepareInputFrame, RejectsOutputFramesAndBadStatesWithoutChangingThem) {
  const FrameMessage base =
      producer_frame({1, 2, 3, nan, nan, nan}, {MarkerState::observed, MarkerState::missing});
  struct Case {
    void (*mutate)(FrameMessage&);
    InputFrameError expected;
  };
  const Case cases[] = {
      {[](FrameMessage& f) { f.session_id = 1; }, InputFrameError::daemon_fields_set},
      {[](FrameMessage& f) { f.receive_time_ns = 1; }, InputFrameError::daemon_fields_set},
      {[](FrameMessage& f) { f.publish_time_ns = -1; }, InputFrameError::daemon_fields_set},
      {[](FrameMessage& f) { f.smoothed = true; }, InputFrameError::output_flags_set},
      {[](FrameMessage& f) {
         f.sd_mm = {1.0f, 2.0f};
       },
       InputFrameError::output_flags_set},
      {[](FrameMessage& f) { f.states[1] = MarkerState::filled_live; },
       InputFrameError::bad_input_state},
      {[](FrameMessage& f) { f.states[0] = MarkerState::input_rejected; },
       InputFrameError::bad_input_state},
      {[](FrameMessage& f) { f.states[0] = MarkerState::unset; }, InputFrameError::mixed_states},
      {[](FrameMessage& f) { f.positions_mm.push_back(0.0); }, InputFrameError::size_mismatch},
  };
  for (const Case& c : cases) {
    FrameMessage frame = base;
    c.mutate(frame);
    const FrameMessage mutated = frame;
    const std::optional<InputFrameError> error = prepare_input_frame(frame);
    ASSERT_TRUE(error.has_value());
    EXPECT_EQ(*error, c.expected) << to_string(c.expected);
    EXPECT_EQ(frame, mutated);
  }
}

}  // namespace
}  // namespace markerfill::protocol
