#pragma once

#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "markerfill/formats/read_options.hpp"
#include "markerfill/formats/result.hpp"
#include "markerfill/formats/trial.hpp"

namespace markerfill::formats {

// Reads the 3D points of a C3D file: Intel, DEC (VAX) and MIPS processor types, int16 storage
// (scaled by POINT:SCALE > 0) and float storage (POINT:SCALE < 0). The file's bytes are kept in
// Trial::c3d_source (analog data and events: c3d_contents below).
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

// What a C3D holds besides the 3D points, decoded for inspection (the C3D writer carries the
// file itself through, see Trial::c3d_source).
struct C3dEvent {
  std::string context;  // EVENT:CONTEXTS ("" for header events)
  std::string label;
  double time_s = 0.0;  // seconds from the start of the trial, as the file states it
};

struct C3dContents {
  // Raw parameter section: from the first parameter block up to the data start, as stored.
  std::vector<std::uint8_t> parameter_section;
  // Analog samples × channels (samples = frames × samples per frame), the values as stored
  // (int16 or float; ANALOG:SCALE / OFFSET not applied). Empty without analog data.
  engine::FrameMatrix analog;
  std::vector<std::string> analog_labels;  // ANALOG:LABELS, one per channel ("" = unnamed)
  double analog_rate_hz = 0.0;             // ANALOG:RATE (0 = not stated)
  // EVENT:USED / CONTEXTS / LABELS / TIMES (TIMES = minutes, seconds per event) when the
  // group has events, else the header events (words 151-234).
  std::vector<C3dEvent> events;
};

// Decodes a whole C3D file's analog data, events and parameter section.
Result<C3dContents> c3d_contents(std::span<const std::uint8_t> bytes, std::string_view source_name);

}  // namespace markerfill::formats
