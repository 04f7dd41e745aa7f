#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "markerfill/engine/types.hpp"

namespace markerfill::formats {

// One marker recording as read from, or written to, a file.
struct Trial {
  std::vector<std::string> labels;   // one per marker, in file order
  double rate_hz = 0.0;              // 0 when the file does not say
  std::string units;                 // length unit as the file names it ("mm", "m", ...); "" = unknown
  std::int64_t first_frame = 1;      // number of the first frame as the file counts
  engine::FrameMatrix positions;     // frames × 3·markers in `units`; NaN = missing

  // Optional, written by writers that support them; empty when absent.
  std::vector<engine::SampleState> states;  // frames × markers, frame-major
  engine::FrameMatrix sd;                   // frames × markers, 1σ in `units`; NaN = none

  [[nodiscard]] std::ptrdiff_t frame_count() const { return positions.rows(); }
  [[nodiscard]] std::ptrdiff_t marker_count() const {
    return static_cast<std::ptrdiff_t>(labels.size());
  }
};

// Millimetres per unit for the usual spellings ("mm", "cm", "m", "millimeters", ...),
// std::nullopt when the unit is empty or unknown.
std::optional<double> millimetres_per_unit(const std::string& units);

}  // namespace markerfill::formats
