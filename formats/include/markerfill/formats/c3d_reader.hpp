#pragma once

#include <cstdint>
#include <filesystem>
#include <span>
#include <string_view>

#include "markerfill/formats/read_options.hpp"
#include "markerfill/formats/result.hpp"
#include "markerfill/formats/trial.hpp"

namespace markerfill::formats {

// Reads the 3D points of a C3D file: Intel, DEC (VAX) and MIPS processor types, int16 storage
// (scaled by POINT:SCALE > 0) and float storage (POINT:SCALE < 0); analog data are skipped.
//
// A sample is missing (NaN in Trial::positions) when its residual word is negative, any
// coordinate is not finite, or X = Y = Z = 0 exactly (the usual "no data" encoding); the
// statistics in the shared data MANIFEST use the same rule. Valid samples keep their residual
// (low byte of the 4th word × |POINT:SCALE|) in Trial::residuals.
//
// Frame count: header last − first + 1 when POINT:FRAMES agrees (or is absent); otherwise
// TRIAL:ACTUAL_START_FIELD / ACTUAL_END_FIELD, then POINT:FRAMES (float, or int16 read as
// unsigned), whichever fits in the data section; a data section too short for the count is an
// error, never a shorter trial. The point count is header word 2 (it fixes the data layout).
// Labels come from POINT:LABELS, LABELS2, ...; points without a label are named "M<n>"
// (1-based). Parameters are located through their "offset to next" fields only, so files that
// omit a description length byte (OptiTrack exports) read correctly.
Result<Trial> read_c3d(const std::filesystem::path& path, const ReadOptions& options = {});

// The same from bytes in memory; `source_name` prefixes error messages.
Result<Trial> parse_c3d(std::span<const std::uint8_t> bytes, std::string_view source_name,
                        const ReadOptions& options = {});

}  // namespace markerfill::formats
