#pragma once

#include <filesystem>
#include <optional>

#include "markerfill/formats/read_options.hpp"
#include "markerfill/formats/result.hpp"
#include "markerfill/formats/trial.hpp"

namespace markerfill::formats {

enum class FileFormat { c3d, trc, csv };

const char* to_string(FileFormat format);

// The format named by the file extension (.c3d, .trc, .csv, any letter case).
std::optional<FileFormat> format_from_extension(const std::filesystem::path& path);

// Reads / writes a trial in the format chosen by the extension; an unknown extension is an
// error value.
Result<Trial> read_trial(const std::filesystem::path& path, const ReadOptions& options = {});
Result<void> write_trial(const std::filesystem::path& path, const Trial& trial);

}  // namespace markerfill::formats
