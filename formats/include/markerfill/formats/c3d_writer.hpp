#pragma once

#include <cstdint>
#include <filesystem>
#include <string_view>
#include <vector>

#include "markerfill/formats/result.hpp"
#include "markerfill/formats/trial.hpp"

namespace markerfill::formats {

// Writes an Intel float C3D (processor type 84, POINT:SCALE < 0) with POINT:USED, SCALE, RATE,
// FRAMES, DATA_START, UNITS, LABELS(2...), DESCRIPTIONS(2...), an ANALOG group with USED 0 and
// TRIAL:ACTUAL_START_FIELD / ACTUAL_END_FIELD (32-bit frame numbers for long trials).
//
// Per sample, following the C3D residual convention:
//  - filled / coasted (Trial::states): valid point with residual 0 (interpolated / modelled);
//  - missing (any coordinate NaN), unfillable or state missing: invalid point, residual word −1,
//  XYZ 0;
//  - otherwise observed: the residual from Trial::residuals when known, else one residual step.
// The residual step (|POINT:SCALE|) is Trial::residual_step when every residual fits in the
// 8-bit residual field with it, else the smallest step that fits, else 0.1 mm in the trial's
// unit. Coordinates are stored as 32-bit floats; camera masks are written as 0. A valid sample
// at exactly 0,0,0 reads back as missing (the C3D "no data" code).
Result<void> write_c3d(const std::filesystem::path& path, const Trial& trial);

// The file contents in memory; `source_name` prefixes error messages.
Result<std::vector<std::uint8_t>> encode_c3d(const Trial& trial, std::string_view source_name);

}  // namespace markerfill::formats
