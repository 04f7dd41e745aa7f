// --occlude specs of `markerfill replay`: parsed, drawn and applied (app/occlusion).
#include "markerfill/app/occlusion.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <set>
#include <string>
#include <variant>
#include <vector>

namespace markerfill::app {
namespace {

const std::vector<std::string> kLabels = {"LASI", "RASI", "Derrick:LKNE", "7"};

std::vector<OcclusionGap> gaps_of(const OcclusionParse& parse) {
  if (const std::string* error = std::get_if<std::string>(&parse)) {
    ADD_FAILURE() << *error;
    return {};
  }
  return std::get<std::vector<OcclusionGap>>(parse);
}

TEST(StreamOcclusion, ExplicitGapsByLabelAndIndex) {
  const std::vector<OcclusionGap> gaps =
      gaps_of(parse_occlusion_spec("RASI:10:5, 0:0:1,Derrick:LKNE:95:5", kLabels, 100));
  const std::vector<OcclusionGap> expected = {{1, 10, 5}, {0, 0, 1}, {2, 95, 5}};
  EXPECT_EQ(gaps, expected);
}

TEST(StreamOcclusion, LabelWinsOverIndex) {
  // "7" is the label of marker 3, not index 7 (out of range).
  const std::vector<OcclusionGap> gaps = gaps_of(parse_occlusion_spec("7:1:2", kLabels, 10));
  ASSERT_EQ(gaps.size(), 1u);
  EXPECT_EQ(gaps[0].marker, 3);
}

TEST(StreamOcclusion, EmptySpecIsNoGaps) {
  EXPECT_TRUE(gaps_of(parse_occlusion_spec("", kLabels, 10)).empty());
}

TEST(StreamOcclusion, ExplicitSpecsRoundTripOverManySeeds) {
  for (unsigned seed = 0; seed < 200; ++seed) {
    std::mt19937 rng(seed);
    const std::int64_t frames = 1 + static_cast<std::int64_t>(rng() % 500);
    const std::size_t count = 1 + rng() % 6;
    std::vector<OcclusionGap> expected;
    std::string spec;
    for (std::size_t k = 0; k < count; ++k) {
      OcclusionGap gap;
      gap.marker = static_cast<std::ptrdiff_t>(rng() % kLabels.size());
      gap.start_frame = static_cast<std::int64_t>(rng() % static_cast<unsigned>(frames));
      gap.length_frames =
          1 + static_cast<std::int64_t>(rng() % static_cast<unsigned>(frames - gap.start_frame));
      expected.push_back(gap);
      // Alternate labels and indices; marker 3's label "7" is not an index, so use its label.
      const bool by_label = rng() % 2 == 0 || gap.marker == 3;
      if (!spec.empty()) spec += ',';
      spec +=
          (by_label ? kLabels[static_cast<std::size_t>(gap.marker)] : std::to_string(gap.marker)) +
          ":" + std::to_string(gap.start_frame) + ":" + std::to_string(gap.length_frames);
    }
    EXPECT_EQ(gaps_of(parse_occlusion_spec(spec, kLabels, frames)), expected) << spec;
  }
}

TEST(StreamOcclusion, RandomGapsAreInRangeAndDeterministic) {
  for (unsigned seed = 0; seed < 100; ++seed) {
    std::mt19937 rng(seed + 1000);
    const std::int64_t frames = 1 + static_cast<std::int64_t>(rng() % 400);
    const std::int64_t length =
        1 + static_cast<std::int64_t>(rng() % static_cast<unsigned>(frames));
    const std::int64_t count = 1 + static_cast<std::int64_t>(rng() % 30);
    const std::string spec = "random:" + std::to_string(count) + ":" + std::to_string(length) +
                             ":" + std::to_string(seed);
    const std::vector<OcclusionGap> gaps = gaps_of(parse_occlusion_spec(spec, kLabels, frames));
    ASSERT_EQ(static_cast<std::int64_t>(gaps.size()), count) << spec;
    for (const OcclusionGap& gap : gaps) {
      EXPECT_GE(gap.marker, 0);
      EXPECT_LT(gap.marker, static_cast<std::ptrdiff_t>(kLabels.size()));
      EXPECT_EQ(gap.length_frames, length);
      EXPECT_GE(gap.start_frame, 0);
      EXPECT_LE(gap.start_frame + gap.length_frames, frames);
    }
    EXPECT_EQ(gaps_of(parse_occlusion_spec(spec, kLabels, frames)), gaps);
  }
}

TEST(StreamOcclusion, RandomGapsCoverMarkersAndStarts) {
  // 2000 draws over 4 markers and 91 starts: every marker and most starts must appear.
  const std::vector<OcclusionGap> gaps =
      gaps_of(parse_occlusion_spec("random:2000:10:7", kLabels, 100));
  std::set<std::ptrdiff_t> markers;
  std::set<std::int64_t> starts;
  for (const OcclusionGap& gap : gaps) {
    markers.insert(gap.marker);
    starts.insert(gap.start_frame);
  }
  EXPECT_EQ(markers.size(), kLabels.size());
  EXPECT_GT(starts.size(), 85u);
  EXPECT_EQ(*starts.rbegin(), 90);
  // Different seeds give different gaps.
  EXPECT_NE(gaps_of(parse_occlusion_spec("random:20:10:1", kLabels, 100)),
            gaps_of(parse_occlusion_spec("random:20:10:2", kLabels, 100)));
  // The default seed is 1.
  EXPECT_EQ(gaps_of(parse_occlusion_spec("random:20:10", kLabels, 100)),
            gaps_of(parse_occlusion_spec("random:20:10:1", kLabels, 100)));
}

TEST(StreamOcclusion, BadSpecsAreOneLineErrors) {
  const std::vector<std::string> bad = {
      "LASI",         "LASI:1",         "NOPE:1:2",   "9:1:2",        "-1:1:2",
      "LASI:x:2",     "LASI:1:2.5",     "LASI:-1:2",  "LASI:1:0",     "LASI:95:6",
      "LASI:100:1",   "random:0:5",     "random:3:0", "random:3:101", "random:a:5",
      "random:3:5:x", "random:3:5:1:2", "LASI:1:2,",  ",LASI:1:2",    "LASI: 1:2 x",
  };
  for (const std::string& spec : bad) {
    const OcclusionParse parse = parse_occlusion_spec(spec, kLabels, 100);
    const std::string* error = std::get_if<std::string>(&parse);
    ASSERT_NE(error, nullptr) << "accepted: " << spec;
    EXPECT_FALSE(error->empty());
    EXPECT_EQ(error->find('\n'), std::string::npos) << *error;
  }
}

TEST(StreamOcclusion, ApplySetsExactlyTheGapsToNaN) {
  for (unsigned seed = 0; seed < 50; ++seed) {
    std::mt19937 rng(seed);
    const Eigen::Index frames = 1 + static_cast<Eigen::Index>(rng() % 60);
    engine::FrameMatrix positions = engine::FrameMatrix::Random(frames, 3 * 4);
    const engine::FrameMatrix original = positions;
    const std::string spec =
        "random:5:" + std::to_string(1 + rng() % frames) + ":" + std::to_string(seed);
    const std::vector<OcclusionGap> gaps = gaps_of(parse_occlusion_spec(spec, kLabels, frames));
    apply_occlusion(positions, gaps);
    for (Eigen::Index t = 0; t < frames; ++t) {
      for (Eigen::Index m = 0; m < 4; ++m) {
        bool in_gap = false;
        for (const OcclusionGap& g : gaps) {
          in_gap = in_gap ||
                   (g.marker == m && t >= g.start_frame && t < g.start_frame + g.length_frames);
        }
        for (int axis = 0; axis < 3; ++axis) {
          if (in_gap) {
            EXPECT_TRUE(std::isnan(positions(t, 3 * m + axis)));
          } else {
            EXPECT_EQ(positions(t, 3 * m + axis), original(t, 3 * m + axis));
          }
        }
      }
    }
  }
}

TEST(StreamOcclusion, DescribeGap) {
  EXPECT_EQ(describe_gap({1, 10, 5}, kLabels), "RASI frames 10..14 (5)");
}

}  // namespace
}  // namespace markerfill::app
