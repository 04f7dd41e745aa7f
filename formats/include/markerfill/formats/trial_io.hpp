#pragma once

#include <filesystem>
#include <optional>
#include <string_view>

#include "markerfill/formats/read_options.hpp"
#include "markerfill/formats/result.hpp"
#include "markerfill/formats/trial.hpp"

namespace markerfill::formats {

// markerfill's own CSV (csv) and the lab exports of lab_exports.hpp (Nexus CSV, QTM TSV,
// Motive CSV).
enum class FileFormat { c3d, trc, csv, nexus_csv, qtm_tsv, motive_csv };

const char* to_string(FileFormat format);

// The format named by the file extension (.c3d, .trc, .csv, .tsv = QTM TSV, any letter case).
std::optional<FileFormat> format_from_extension(const std::filesystem::path& path);

// The format of a file's first bytes: a C3D header, a TRC, Nexus, QTM or Motive header, else
// std::nullopt (markerfill's CSV has no signature).
std::optional<FileFormat> format_from_content(std::string_view head);

// read_trial reads the format the content shows (whatever the extension: a Nexus export saved
// as .txt reads as Nexus), else the one the extension names; neither is an error value.
// write_trial writes the format the extension names, except that a trial read from a Nexus CSV
// is written as Nexus CSV to a .csv path (the layout it came in); .tsv is QTM TSV.
Result<Trial> read_trial(const std::filesystem::path& path, const ReadOptions& options = {});
Result<void> write_trial(const std::filesystem::path& path, const Trial& trial);

}  // namespace markerfill::formats
