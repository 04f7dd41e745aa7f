#pragma once

#include <filesystem>
#include <string>
#include <string_view>

#include "markerfill/formats/read_options.hpp"
#include "markerfill/formats/result.hpp"
#include "markerfill/formats/trial.hpp"

// Readers (and writers) for the text exports of the capture systems labs use, written from the
// vendors' documented layouts (docs/formats.md). Each reader takes the unit and the rate from
// the file's header; ReadOptions fill in only what a file does not state.
namespace markerfill::formats {

// Trial::source_format of trials these readers return; write_trial writes a trial whose
// source_format starts with one of them back in the same layout (.csv / .tsv output).
inline constexpr std::string_view kNexusCsvFormat = "Vicon Nexus trajectory CSV";
inline constexpr std::string_view kQtmTsvFormat = "Qualisys QTM 3D TSV";
inline constexpr std::string_view kMotiveCsvFormat = "OptiTrack Motive CSV";

// Vicon Nexus "Export ASCII / CSV" of trajectories. The Trajectories section (other sections,
// e.g. Devices before it or Model Outputs after it, are skipped):
//   Trajectories
//   <rate in Hz>
//   ,,<Subject:Marker>,,,<Subject:Marker>,,,...     (name in the first column of each marker)
//   Frame,Sub Frame,X,Y,Z,X,Y,Z,...
//   ,,mm,mm,mm,mm,mm,mm,...                          (unit per column)
//   1,0,<x>,<y>,<z>,...                              (empty cells: marker missing)
// ending at a blank line or the end of the file. Labels keep the subject prefix.
Result<Trial> parse_nexus_csv(std::string_view text, std::string_view source_name,
                              const ReadOptions& options = {});
// Writes that layout (Sub Frame 0, missing samples as empty cells, unit row from
// Trial::units, mm when it names none). Needs a rate (the header line).
Result<std::string> encode_nexus_csv(const Trial& trial, std::string_view source_name);

// Qualisys QTM TSV export of 3D data: tab-separated header lines "KEY<TAB>value..."
// (NO_OF_FRAMES, NO_OF_MARKERS, FREQUENCY, MARKER_NAMES, ...), optionally a column header line
// "Frame<TAB>Time<TAB><name> X<TAB><name> Y<TAB><name> Z...", then one row per frame (Frame and
// Time columns only with the column header). Positions are millimetres (QTM's 3D unit). A sample
// is missing when a coordinate is empty, NULL or NaN, or all three are exactly 0 (QTM's "zero
// for missing" option).
Result<Trial> parse_qtm_tsv(std::string_view text, std::string_view source_name,
                            const ReadOptions& options = {});
// Writes the header (FILE_VERSION 2.0.0 ... MARKER_NAMES), the column header and rows with
// missing samples as empty cells; positions converted to mm from Trial::units (unnamed: mm).
Result<std::string> encode_qtm_tsv(const Trial& trial, std::string_view source_name);

// OptiTrack Motive CSV export (format 1.2x): a first line of "key,value" pairs (Format Version,
// Capture Frame Rate, Export Frame Rate, Length Units, ...), then the rows "Type", "Name", "ID"
// (their label in the second column), a row naming each column's quantity (Position, Rotation,
// ...) and "Frame,Time (Seconds),X,Y,Z,...". Markers are the columns of Type "Marker" with
// Position X, Y, Z (rigid bodies, bones, marker constraints and "Unlabeled" markers are left
// out); empty cells are missing. Rate: Export Frame Rate (else Capture Frame Rate); unit: Length
// Units as the file names it ("Meters", "Millimeters", ...).
Result<Trial> parse_motive_csv(std::string_view text, std::string_view source_name,
                               const ReadOptions& options = {});

// Which of the layouts above (or markerfill's own CSV / TRC) a text starts with: the format's
// source_format constant, "TRC", "CSV" or "" (not a text format markerfill knows).
std::string_view detect_text_format(std::string_view head);

}  // namespace markerfill::formats
