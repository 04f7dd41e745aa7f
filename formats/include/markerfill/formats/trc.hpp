#pragma once

#include <filesystem>
#include <string>
#include <string_view>

#include "markerfill/formats/read_options.hpp"
#include "markerfill/formats/result.hpp"
#include "markerfill/formats/trial.hpp"

namespace markerfill::formats {

// TRC (OpenSim / Motion Analysis) marker files: tab separated text.
//   line 1  PathFileType 4 (X/Y/Z) <name>
//   line 2  DataRate CameraRate NumFrames NumMarkers Units OrigDataRate OrigDataStartFrame
//           OrigNumFrames            (keys; line 3 holds the values in the same order)
//   line 4  Frame# Time <label 1> "" "" <label 2> "" "" ...
//   line 5  "" "" X1 Y1 Z1 X2 Y2 Z2 ...
//   then (after optional blank lines) one row per frame: frame number, time, 3 per marker.
// Header lines 2-3 are split on any run of spaces / tabs, so padded and double-tab headers
// read correctly. A coordinate field that is empty or "nan" (any case) is missing; a marker at
// exactly 0,0,0 is missing (TRC convention for unseen markers). Extra empty fields at the end of
// a row are ignored; any other field count, a non-numeric field or a frame count different
// from NumFrames is an error. Units come from the header; Trial::first_frame from the first
// row's frame number; Trial::time_s from the Time column and Trial::trc_origin from the header
// (written back by write_trc).
Result<Trial> read_trc(const std::filesystem::path& path, const ReadOptions& options = {});
Result<Trial> parse_trc(std::string_view text, std::string_view source_name,
                        const ReadOptions& options = {});

// Writes the five header lines (PathFileType line names the file by `file_name`; CameraRate,
// OrigDataRate, OrigDataStartFrame and OrigNumFrames from Trial::trc_origin where set), a blank
// line, then Frame# (first_frame + i), Time (Trial::time_s when it has a value per frame, else
// i / rate_hz, empty when the rate is 0) and X Y Z
// per marker, missing samples as empty fields. Numbers use the shortest text that reads back
// exactly. The trial must have units, and labels without tabs or line breaks.
Result<void> write_trc(const std::filesystem::path& path, const Trial& trial);
Result<std::string> encode_trc(const Trial& trial, std::string_view file_name);

}  // namespace markerfill::formats
