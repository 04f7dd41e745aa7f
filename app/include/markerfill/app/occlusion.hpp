#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "markerfill/engine/types.hpp"

namespace markerfill::app {

// One artificial gap: `length_frames` frames of marker `marker` from row `start_frame`
// (0-based rows of the trial, not the file's frame numbers).
struct OcclusionGap {
  std::ptrdiff_t marker = 0;
  std::int64_t start_frame = 0;
  std::int64_t length_frames = 0;

  friend bool operator==(const OcclusionGap&, const OcclusionGap&) = default;
};

// The gaps of an --occlude spec, or a one-line reason why the spec is invalid.
using OcclusionParse = std::variant<std::vector<OcclusionGap>, std::string>;

// Parses a comma-separated list of
//   marker:start:length       marker by label, or by 0-based index when no label matches;
//                             start and length in frames (0-based start, length >= 1)
//   random:N:LEN[:SEED]       N gaps of LEN frames on uniformly drawn markers and starts,
//                             deterministic for a given SEED (default 1)
// A gap must lie inside the trial (start + length <= frame_count). Labels containing ':' work
// because start and length are the last two fields. An empty spec is no gaps.
[[nodiscard]] OcclusionParse parse_occlusion_spec(std::string_view spec,
                                                  const std::vector<std::string>& labels,
                                                  std::int64_t frame_count);

// Sets every coordinate inside the gaps to NaN. Gaps must be in range (as parsed).
void apply_occlusion(engine::FrameMatrix& positions, const std::vector<OcclusionGap>& gaps);

// "LASI frames 100..149 (50)" with the 0-based row range, inclusive.
[[nodiscard]] std::string describe_gap(const OcclusionGap& gap,
                                       const std::vector<std::string>& labels);

}  // namespace markerfill::app
