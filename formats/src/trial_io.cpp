#include "markerfill/formats/trial_io.hpp"

#include <string>

#include "markerfill/formats/c3d_reader.hpp"
#include "markerfill/formats/c3d_writer.hpp"
#include "markerfill/formats/csv.hpp"
#include "markerfill/formats/trc.hpp"
#include "text_fields.hpp"

namespace markerfill::formats {

namespace {

IoError unknown_extension(const std::filesystem::path& path) {
  const std::string extension = path.extension().string();
  return io_error(path.string(),
                  (extension.empty() ? std::string("no file extension")
                                     : "unknown file extension '" + extension + "'") +
                      " (expected .c3d, .trc or .csv)");
}

}  // namespace

const char* to_string(FileFormat format) {
  switch (format) {
    case FileFormat::c3d:
      return "C3D";
    case FileFormat::trc:
      return "TRC";
    case FileFormat::csv:
      return "CSV";
  }
  return "unknown";
}

std::optional<FileFormat> format_from_extension(const std::filesystem::path& path) {
  const std::string extension = path.extension().string();
  if (detail::iequals(extension, ".c3d")) {
    return FileFormat::c3d;
  }
  if (detail::iequals(extension, ".trc")) {
    return FileFormat::trc;
  }
  if (detail::iequals(extension, ".csv")) {
    return FileFormat::csv;
  }
  return std::nullopt;
}

Result<Trial> read_trial(const std::filesystem::path& path, const ReadOptions& options) {
  const std::optional<FileFormat> format = format_from_extension(path);
  if (!format) {
    return unknown_extension(path);
  }
  switch (*format) {
    case FileFormat::c3d:
      return read_c3d(path, options);
    case FileFormat::trc:
      return read_trc(path, options);
    case FileFormat::csv:
      return read_csv(path, options);
  }
  return unknown_extension(path);
}

Result<void> write_trial(const std::filesystem::path& path, const Trial& trial) {
  const std::optional<FileFormat> format = format_from_extension(path);
  if (!format) {
    return unknown_extension(path);
  }
  switch (*format) {
    case FileFormat::c3d:
      return write_c3d(path, trial);
    case FileFormat::trc:
      return write_trc(path, trial);
    case FileFormat::csv:
      return write_csv(path, trial);
  }
  return unknown_extension(path);
}

}  // namespace markerfill::formats
