#pragma once

#include <cstdint>
#include <optional>

#include "markerfill/engine/offline_filler.hpp"
#include "markerfill/engine/types.hpp"

namespace markerfill::engine {

// Which gaps of a filled trial are trusted. A gap is a run of frames where a marker is not
// observed in the input. Nexus refuses fills without data on both sides; QTM and Kinetics
// Toolkit cap the gap length: the policy can do both. Frames where no marker at all is
// observed are never trusted (a frozen pose is not a measurement).
enum class EdgeGaps : std::uint8_t {
  leave,  // gaps touching the first or last frame stay missing
  fill,   // extrapolated as the filler did
};

struct GapPolicy {
  EdgeGaps edges = EdgeGaps::leave;
  std::optional<std::int64_t> max_gap_frames;  // longer gaps stay missing; none = no cap
};

// Samples the policy took back (estimates set to missing), each counted once, in this order of
// precedence. Samples the filler left without an estimate (unfillable) are not counted.
struct GapPolicyCounts {
  std::int64_t edge_gap_samples = 0;     // in gaps touching the first or last frame (leave)
  std::int64_t long_gap_samples = 0;     // in gaps longer than the cap
  std::int64_t empty_frame_samples = 0;  // in frames with no marker observed, otherwise trusted
  [[nodiscard]] std::int64_t total() const {
    return edge_gap_samples + long_gap_samples + empty_frame_samples;
  }
};

// Sets every untrusted estimate of `result` (the fill of `input`) to SampleState::missing: NaN
// position and sd, no predictor. Observed and unfillable samples are never touched. When `report`
// is given its filled / unfillable sample counts and coasted frames are recounted from the states.
GapPolicyCounts apply_gap_policy(const FrameMatrix& input, const GapPolicy& policy,
                                 FillResult& result, FillReport* report = nullptr);

}  // namespace markerfill::engine
