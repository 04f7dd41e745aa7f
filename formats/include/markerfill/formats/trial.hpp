#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "markerfill/common/expected.hpp"
#include "markerfill/engine/types.hpp"

namespace markerfill::formats {

// One marker recording as read from, or written to, a file.
struct Trial {
  std::vector<std::string> labels;  // one per marker, in file order
  double rate_hz = 0.0;             // 0 when the file does not say
  std::string units;              // length unit as the file names it ("mm", "m", ...); "" = unknown
  std::int64_t first_frame = 1;   // number of the first frame as the file counts
  engine::FrameMatrix positions;  // frames × 3·markers in `units`; NaN = missing

  // Optional, written by writers that support them; empty when absent.
  std::vector<engine::SampleState> states;  // frames × markers, frame-major
  engine::FrameMatrix sd;                   // frames × markers, 1σ in `units`; NaN = none
  std::vector<std::uint8_t> predictors;     // frames × markers, engine::PredictorBits

  // Metadata for display and for writing back; empty / 0 when the source has none.
  std::string
      source_format;  // how the file stored the data, e.g. "C3D Intel float, POINT:SCALE -0.1"
  std::vector<std::string> descriptions;  // per marker (C3D POINT:DESCRIPTIONS); empty = none
  // C3D residuals: frames × markers in `units`, >= 0 for a valid sample (0 = the source marked
  // it interpolated or modelled); NaN where the sample is missing or its residual is unknown.
  engine::FrameMatrix residuals;
  // Quantum of the C3D residual byte (|POINT:SCALE|, in `units`); lets writers store the
  // residuals back exactly. 0 = unknown.
  double residual_step = 0.0;
  // C3D input only: the file the trial was read from, byte for byte (header, parameter section,
  // 3D and analog data). write_c3d carries it through and rewrites only the point samples that
  // changed (c3d_writer.hpp); null for trials from other formats.
  std::shared_ptr<const std::vector<std::uint8_t>> c3d_source;
  // TRC input only: the Time column as the file gives it (seconds per frame; NaN where a row
  // has none) and the header values write_trc writes back (CameraRate, OrigDataRate,
  // OrigDataStartFrame, OrigNumFrames). Empty: writers use i / rate_hz and the trial's own.
  std::vector<double> time_s;
  struct TrcOrigin {
    std::optional<double> camera_rate_hz;
    std::optional<double> orig_data_rate_hz;
    std::optional<std::int64_t> orig_data_start_frame;
    std::optional<std::int64_t> orig_frame_count;
  };
  TrcOrigin trc_origin;

  [[nodiscard]] std::ptrdiff_t frame_count() const { return positions.rows(); }
  [[nodiscard]] std::ptrdiff_t marker_count() const {
    return static_cast<std::ptrdiff_t>(labels.size());
  }
};

// Millimetres per unit for the usual spellings ("mm", "cm", "m", "millimeters", ...),
// std::nullopt when the unit is empty or unknown.
std::optional<double> millimetres_per_unit(const std::string& units);

// Success when the fields of `trial` fit together, else why not (positions columns vs labels,
// states / sd / residuals / descriptions sizes). Writers refuse such trials.
Expected<void, Error> check_shape(const Trial& trial);

// Per-sample states from the C3D residuals (frames × markers, frame-major) for a trial read
// without states: valid samples with residual 0 (the C3D convention for interpolated / modelled
// points, which write_c3d uses for filled samples) are `filled`, other valid samples
// `observed`, the rest `missing`. Empty when the trial has states already, has no residuals,
// or no valid sample has a residual other than 0 (a writer that stores no residuals).
std::vector<engine::SampleState> states_from_residuals(const Trial& trial);

// Number of marker samples that are missing (any coordinate non-finite).
std::ptrdiff_t missing_sample_count(const Trial& trial);

}  // namespace markerfill::formats
