#pragma once

#include <cstdint>
#include <filesystem>
#include <string_view>
#include <vector>

#include "markerfill/formats/result.hpp"
#include "markerfill/formats/trial.hpp"

namespace markerfill::formats {

// Writes a C3D file.
//
// Carry-through: a trial read from a C3D (Trial::c3d_source) that still has the file's labels,
// frame count, first frame and unit is written as a copy of that file — header, every parameter
// group, analog data and anything else byte for byte, in the file's own storage (Intel / DEC /
// MIPS, int16 / float, POINT:SCALE). Only the point words of samples that differ from the file
// are rewritten:
//  - filled / coasted (Trial::states): the new XYZ and a 4th word of 0 (valid, residual 0, no
//    camera: the C3D convention for interpolated / modelled points);
//  - observed samples keep their words; when their XYZ or residual differ from the file, the new
//    value is written and the camera-mask byte kept;
//  - a valid sample of the file that is now missing / unfillable: XYZ 0, 4th word −1 (invalid).
// A changed coordinate that does not fit int16 storage at POINT:SCALE is an error.
// Markers appended after the file's own widen every frame (their points between the file's and
// the analog data): POINT:LABELS / DESCRIPTIONS (and continuations) are rebuilt for all markers,
// POINT:USED, POINT:DATA_START, the parameter block count and header words 2 and 9 updated;
// every other parameter and all analog data are copied unchanged.
//
// Otherwise (another source format, markers removed / renamed / reordered, or the frame count,
// first frame or unit changed) a minimal Intel
// float C3D (processor type 84, POINT:SCALE < 0) with POINT:USED, SCALE, RATE, FRAMES,
// DATA_START, UNITS, LABELS(2...), DESCRIPTIONS(2...), an ANALOG group with USED 0 and
// TRIAL:ACTUAL_START_FIELD / ACTUAL_END_FIELD (32-bit frame numbers for long trials).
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
