#pragma once

#include <string>
#include <vector>

#include "markerfill/engine/types.hpp"

namespace markerfill::bench {

// A complete real recording in mm.
struct Recording {
  std::string name;
  double rate_hz = 0.0;
  engine::FrameMatrix frames_mm;
};

// Complete recordings for benchmarks: from ../shared/data when it is there, else from the
// bundled tests/data. `source` says which directory was used.
std::vector<Recording> load_complete_recordings(std::string& source);

// A marker set of `markers` markers × `frames` frames made of real recordings side by side:
// recordings are taken in turn (all their markers, the last one cut to size), each looping in
// time; the c-th reuse of a recording starts c·T/3 frames later and is shifted 2 m along x so
// that copies are not identical. `description` lists what was used.
engine::FrameMatrix side_by_side(const std::vector<Recording>& recordings, Eigen::Index markers,
                                 Eigen::Index frames, std::string& description);

// One recording looped in time to at least `frames` frames.
engine::FrameMatrix looped(const Recording& recording, Eigen::Index frames);

// The median of `values` (NaN when empty).
double median(std::vector<double> values);

// Deterministic gaps: about `fraction` of the samples set to NaN, in runs of 10..60 frames.
void punch_gaps(engine::FrameMatrix& frames_mm, double fraction, unsigned seed);

}  // namespace markerfill::bench
