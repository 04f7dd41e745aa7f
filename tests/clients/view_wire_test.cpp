// The binary messages of `markerfill view` (layout in clients/web/README.md), read back at the
// documented offsets.
#include "view_wire.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>

namespace markerfill::clients {
namespace {

using protocol::MarkerState;

template <class T>
T at(const std::string& bytes, std::size_t offset) {
  T value;
  EXPECT_LE(offset + sizeof(T), bytes.size());
  std::memcpy(&value, bytes.data() + offset, sizeof(T));
  return value;
}

protocol::FrameMessage frame_of(std::vector<MarkerState> states, bool with_sd) {
  protocol::FrameMessage f;
  f.stream = "walk";
  f.sequence = 42;
  f.source_frame = 1234;
  f.metadata_version = 3;
  f.receive_time_ns = 1'000'000'000;
  f.publish_time_ns = 1'000'250'000;
  for (std::size_t i = 0; i < states.size(); ++i) {
    for (int a = 0; a < 3; ++a) f.positions_mm.push_back(100.0 * static_cast<double>(i) + a);
    if (with_sd) f.sd_mm.push_back(0.5f + static_cast<float>(i));
  }
  f.states = std::move(states);
  return f;
}

TEST(ViewWire, FrameFieldsAtTheirOffsets) {
  const protocol::FrameMessage f = frame_of(
      {MarkerState::observed, MarkerState::filled_smoothed, MarkerState::unfillable}, true);
  std::string out;
  encode_view_frame(f, {.frames_skipped = 7, .latency_ms = 2.5, .run = 513}, {1, 2, 0}, out);
  const std::size_t n = 3;
  // 48 header + 36 positions + 3 states + 1 pad + 12 sd + 3 predictors.
  ASSERT_EQ(out.size(), 48 + 12 * n + 4 + 4 * n + n);
  EXPECT_EQ(at<std::uint8_t>(out, 0), view_kind_frame);
  EXPECT_EQ(at<std::uint8_t>(out, 1), view_flag_has_sd | view_flag_has_predictors);
  EXPECT_EQ(at<std::uint16_t>(out, 2), 513u);
  EXPECT_EQ(at<std::uint32_t>(out, 4), n);
  EXPECT_EQ(at<std::uint32_t>(out, 8), 3u);
  EXPECT_EQ(at<std::uint32_t>(out, 12), 7u);
  EXPECT_EQ(at<double>(out, 16), 42.0);
  EXPECT_EQ(at<double>(out, 24), 1234.0);
  EXPECT_EQ(at<double>(out, 32), 2.5);
  EXPECT_DOUBLE_EQ(at<double>(out, 40), 0.25);
  for (std::size_t c = 0; c < 3 * n; ++c) {
    EXPECT_EQ(at<float>(out, 48 + 4 * c), static_cast<float>(f.positions_mm[c]));
  }
  EXPECT_EQ(at<std::uint8_t>(out, 84), 1);
  EXPECT_EQ(at<std::uint8_t>(out, 85), 4);
  EXPECT_EQ(at<std::uint8_t>(out, 86), 5);
  EXPECT_EQ(at<std::uint8_t>(out, 87), 0);  // padding
  EXPECT_EQ(at<float>(out, 88), 0.5f);
  EXPECT_EQ(at<float>(out, 96), 2.5f);
  EXPECT_EQ(at<std::uint8_t>(out, 100), 1);
  EXPECT_EQ(at<std::uint8_t>(out, 101), 2);
}

TEST(ViewWire, SdAlignedForEveryMarkerCount) {
  for (std::size_t n = 1; n <= 9; ++n) {
    std::vector<MarkerState> states(n, MarkerState::filled_live);
    std::string out;
    encode_view_frame(frame_of(states, true), {}, {}, out);
    const std::size_t sd_offset = (48 + 13 * n + 3) / 4 * 4;
    ASSERT_EQ(out.size(), sd_offset + 4 * n) << n;
    EXPECT_EQ(at<float>(out, sd_offset + 4 * (n - 1)), 0.5f + static_cast<float>(n - 1)) << n;
    // Without sd and predictors nothing follows the (padded) states.
    encode_view_frame(frame_of(states, false), {}, {}, out);
    EXPECT_EQ(out.size(), sd_offset) << n;
  }
}

TEST(ViewWire, WarmingUpAndCoastedFlags) {
  using S = MarkerState;
  EXPECT_EQ(frame_condition_flags(frame_of({S::observed, S::missing}, false)),
            view_flag_warming_up);
  EXPECT_EQ(frame_condition_flags(frame_of({S::observed, S::filled_live}, false)), 0);
  EXPECT_EQ(frame_condition_flags(frame_of({S::filled_live, S::filled_live}, false)),
            view_flag_coasted);
  EXPECT_EQ(frame_condition_flags(frame_of({S::observed, S::observed}, false)), 0);
  std::string out;
  encode_view_frame(frame_of({S::filled_smoothed, S::unfillable}, true), {}, {}, out);
  EXPECT_EQ(at<std::uint8_t>(out, 1), view_flag_has_sd | view_flag_coasted);
  // Complete frames during warm-up: only the Metadata (model not ready) tells.
  encode_view_frame(frame_of({S::observed, S::observed}, false), {.warming_up = true}, {}, out);
  EXPECT_EQ(at<std::uint8_t>(out, 1), view_flag_warming_up);
}

TEST(ViewWire, PredictorsOfTheWrongSizeAreLeftOut) {
  std::string out;
  encode_view_frame(frame_of({MarkerState::filled_live, MarkerState::observed}, false), {}, {1},
                    out);
  EXPECT_EQ(at<std::uint8_t>(out, 1) & view_flag_has_predictors, 0);
  EXPECT_EQ(out.size(), 48u + 24u + 4u);
}

TEST(ViewWire, TrialInMillimetresWithStatesAndSd) {
  formats::Trial trial;
  trial.labels = {"A", "B"};
  trial.rate_hz = 50.0;
  trial.units = "m";
  trial.first_frame = 11;
  trial.positions.resize(3, 6);
  for (Eigen::Index r = 0; r < 3; ++r) {
    for (Eigen::Index c = 0; c < 6; ++c)
      trial.positions(r, c) = 0.001 * static_cast<double>(10 * r + c);
  }
  trial.positions(2, 3) = std::numeric_limits<double>::quiet_NaN();
  using E = engine::SampleState;
  trial.states = {E::observed, E::filled, E::observed, E::coasted, E::observed, E::missing};
  trial.sd.setConstant(3, 2, std::numeric_limits<double>::quiet_NaN());
  trial.sd(0, 1) = 0.004;
  const std::string out = encode_view_trial(trial, 1000.0);
  ASSERT_EQ(out.size(), 32u + 3 * 24 + 8 + 3 * 8);
  EXPECT_EQ(at<std::uint8_t>(out, 0), view_kind_trial);
  EXPECT_EQ(at<std::uint8_t>(out, 1), view_flag_has_states | view_flag_has_sd);
  EXPECT_EQ(at<std::uint32_t>(out, 4), 2u);
  EXPECT_EQ(at<std::uint32_t>(out, 8), 3u);
  EXPECT_EQ(at<float>(out, 12), 50.0f);
  EXPECT_EQ(at<double>(out, 16), 11.0);
  EXPECT_FLOAT_EQ(at<float>(out, 32 + 4 * (6 + 4)), 14.0f);  // row 1, column 4, in mm
  EXPECT_TRUE(std::isnan(at<float>(out, 32 + 4 * (12 + 3))));
  const std::size_t states = 32 + 3 * 24;
  EXPECT_EQ(at<std::uint8_t>(out, states + 1), 4);  // filled -> filled_smoothed
  EXPECT_EQ(at<std::uint8_t>(out, states + 3), view_state_coasted);
  EXPECT_EQ(at<std::uint8_t>(out, states + 5), 2);  // missing
  EXPECT_FLOAT_EQ(at<float>(out, states + 8 + 4), 4.0f);
}

TEST(ViewWire, RawTrialHasNoStateOrSdBlocks) {
  formats::Trial trial;
  trial.labels = {"A"};
  trial.positions.setZero(4, 3);
  const std::string out = encode_view_trial(trial, 1.0);
  EXPECT_EQ(at<std::uint8_t>(out, 1), 0);
  EXPECT_EQ(out.size(), 32u + 4 * 12);
}

}  // namespace
}  // namespace markerfill::clients
