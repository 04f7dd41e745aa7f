#include "markerfill/formats/trial_io.hpp"

#include <string>

#include "file_io.hpp"
#include "markerfill/formats/c3d_reader.hpp"
#include "markerfill/formats/c3d_writer.hpp"
#include "markerfill/formats/csv.hpp"
#include "markerfill/formats/lab_exports.hpp"
#include "markerfill/formats/trc.hpp"
#include "text_fields.hpp"

namespace markerfill::formats {

namespace {

IoError unknown_extension(const std::filesystem::path& path) {
  const std::string extension = path.extension().string();
  return io_error(path.string(),
                  (extension.empty() ? std::string("no file extension")
                                     : "unknown file extension '" + extension + "'") +
                      " (expected .c3d, .trc, .csv or .tsv)");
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
    case FileFormat::nexus_csv:
      return "Nexus CSV";
    case FileFormat::qtm_tsv:
      return "QTM TSV";
    case FileFormat::motive_csv:
      return "Motive CSV";
  }
  return "unknown";
}

std::optional<FileFormat> format_from_content(std::string_view head) {
  // C3D header: the parameter section's block number (a control byte), then the key 0x50.
  if (head.size() >= 512 && static_cast<unsigned char>(head[0]) >= 1 &&
      static_cast<unsigned char>(head[0]) < 0x20 && static_cast<unsigned char>(head[1]) == 0x50) {
    return FileFormat::c3d;
  }
  if (head.substr(0, 3) == "\xEF\xBB\xBF") head.remove_prefix(3);
  detail::LineReader lines(head);
  std::string_view line;
  while (lines.next(line) && detail::is_blank(line)) {
  }
  const std::string_view first = detail::trim(line);
  const auto starts = [&](std::string_view word) {
    return first.size() >= word.size() && detail::iequals(first.substr(0, word.size()), word);
  };
  if (starts("PathFileType")) return FileFormat::trc;
  if (starts("Format Version,")) return FileFormat::motive_csv;
  if (starts("NO_OF_FRAMES\t") || starts("FILE_VERSION\t")) return FileFormat::qtm_tsv;
  // Nexus: a section title alone on its line, Trajectories or (before it) Devices.
  std::string_view title = first.substr(0, first.find(','));
  if (first.find_first_not_of(',', title.size()) == std::string_view::npos &&
      (detail::iequals(title, "Trajectories") || detail::iequals(title, "Devices"))) {
    return FileFormat::nexus_csv;
  }
  return std::nullopt;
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
  if (detail::iequals(extension, ".tsv")) {
    return FileFormat::qtm_tsv;
  }
  return std::nullopt;
}

Result<Trial> read_trial(const std::filesystem::path& path, const ReadOptions& options) {
  const std::optional<FileFormat> by_extension = format_from_extension(path);
  if (by_extension == FileFormat::c3d) {
    return read_c3d(path, options);
  }
  Result<detail::FileText> text = detail::map_file_text(path);
  if (!text) {
    return text.error();
  }
  const std::string_view view = text.value().view();
  const std::string name = path.string();
  const std::optional<FileFormat> format = format_from_content(view.substr(0, 4096));
  switch (format.value_or(by_extension.value_or(FileFormat::c3d))) {
    case FileFormat::c3d:
      if (format) return read_c3d(path, options);
      return unknown_extension(path);
    case FileFormat::trc:
      return parse_trc(view, name, options);
    case FileFormat::csv:
      return parse_csv(view, name, options);
    case FileFormat::nexus_csv:
      return parse_nexus_csv(view, name, options);
    case FileFormat::qtm_tsv:
      return parse_qtm_tsv(view, name, options);
    case FileFormat::motive_csv:
      return parse_motive_csv(view, name, options);
  }
  return unknown_extension(path);
}

namespace {

Result<void> write_text(const std::filesystem::path& path, const Result<std::string>& text) {
  if (!text) return text.error();
  return detail::write_file(path, text.value());
}

bool starts_with(const std::string& text, std::string_view prefix) {
  return text.rfind(prefix, 0) == 0;
}

}  // namespace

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
      if (starts_with(trial.source_format, kNexusCsvFormat)) {
        return write_text(path, encode_nexus_csv(trial, path.string()));
      }
      return write_csv(path, trial);
    case FileFormat::qtm_tsv:
      return write_text(path, encode_qtm_tsv(trial, path.string()));
    case FileFormat::nexus_csv:
      return write_text(path, encode_nexus_csv(trial, path.string()));
    case FileFormat::motive_csv:
      break;  // never named by an extension
  }
  return unknown_extension(path);
}

}  // namespace markerfill::formats
