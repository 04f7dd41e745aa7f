#include <algorithm>
#include <cctype>
#include <cmath>
#include <exception>
#include <map>
#include <new>
#include <vector>

#include "lab_table.hpp"
#include "markerfill/formats/lab_exports.hpp"
#include "text_encoders.hpp"
#include "text_fields.hpp"

namespace markerfill::formats {

namespace {

std::string at_line(std::size_t line) {
  return "line " + std::to_string(line) + ": ";
}

bool is_header_key(std::string_view field) {
  field = detail::trim(field);
  if (field.empty()) return false;
  for (char c : field) {
    if (!(std::isupper(static_cast<unsigned char>(c)) || c == '_' ||
          std::isdigit(static_cast<unsigned char>(c)))) {
      return false;
    }
  }
  return std::isupper(static_cast<unsigned char>(field[0])) != 0;
}

Result<Trial> parse_unchecked(std::string_view text, std::string_view name,
                              const ReadOptions& options) {
  if (text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);
  detail::LineReader lines(text);
  std::string_view line;
  std::vector<std::string_view> fields;
  std::map<std::string, std::vector<std::string>, std::less<>> header;
  std::size_t data_start = 0;
  std::size_t lines_before_data = 0;
  bool column_header = false;
  std::vector<std::string_view> titles;
  while (true) {
    const std::size_t start = lines.position();
    const std::size_t before = lines.line_number();
    if (!lines.next(line)) {
      data_start = text.size();
      lines_before_data = lines.line_number();
      break;
    }
    if (detail::is_blank(line)) continue;
    detail::split(line, '\t', fields);
    if (detail::iequals(detail::trim(fields[0]), "Frame")) {
      column_header = true;
      titles = fields;
      data_start = lines.position();
      lines_before_data = lines.line_number();
      break;
    }
    if (!is_header_key(fields[0])) {
      data_start = start;
      lines_before_data = before;
      break;
    }
    std::vector<std::string>& values = header[std::string(detail::trim(fields[0]))];
    values.clear();
    for (std::size_t i = 1; i < fields.size(); ++i) values.emplace_back(detail::trim(fields[i]));
  }
  const auto value = [&](std::string_view key) -> std::string {
    const auto found = header.find(key);
    return found == header.end() || found->second.empty() ? std::string() : found->second[0];
  };
  if (header.find("NO_OF_FRAMES") == header.end() || header.find("MARKER_NAMES") == header.end()) {
    return io_error(name, "no NO_OF_FRAMES / MARKER_NAMES header (a QTM TSV 3D export)");
  }
  const std::string included = value("DATA_INCLUDED");
  if (!included.empty() && !detail::iequals(included, "3D")) {
    return io_error(name, "DATA_INCLUDED is " + detail::quote_field(included) +
                              ", not 3D (only 3D exports hold marker positions)");
  }
  Trial trial;
  for (const std::string& label : header["MARKER_NAMES"]) {
    if (!label.empty()) trial.labels.push_back(label);
  }
  if (const std::string count = value("NO_OF_MARKERS"); !count.empty()) {
    const std::optional<std::int64_t> n = detail::parse_integer(count);
    if (!n || *n != static_cast<std::int64_t>(trial.labels.size())) {
      return io_error(name, "NO_OF_MARKERS " + detail::quote_field(count) + " disagrees with the " +
                                std::to_string(trial.labels.size()) + " MARKER_NAMES");
    }
  }
  detail::TableLayout layout;
  layout.separator = '\t';
  layout.zero_is_missing = true;
  layout.null_is_missing = true;
  if (column_header) {
    std::size_t c = 0;
    if (c < titles.size() && detail::iequals(detail::trim(titles[c]), "Frame")) {
      layout.frame_column = c++;
    }
    if (c < titles.size() && detail::iequals(detail::trim(titles[c]), "Time")) {
      layout.time_column = c++;
    }
    std::map<std::string, std::size_t, std::less<>> column_of;
    for (std::size_t k = c; k < titles.size(); ++k) {
      column_of.emplace(std::string(detail::trim(titles[k])), k);
    }
    for (const std::string& label : trial.labels) {
      std::array<std::size_t, 3> xyz{};
      for (std::size_t axis = 0; axis < 3; ++axis) {
        const auto found = column_of.find(label + " " + "XYZ"[axis]);
        if (found == column_of.end()) {
          return io_error(name, at_line(lines_before_data) + "no column " +
                                    detail::quote_field(label + " " + "XYZ"[axis]));
        }
        xyz[axis] = found->second;
      }
      layout.xyz.push_back(xyz);
    }
  } else {
    // Without the column header a row is the coordinates, or Frame and Time before them.
    std::string_view first_row;
    detail::LineReader peek(text.substr(data_start));
    while (peek.next(first_row) && detail::is_blank(first_row)) {
    }
    detail::split(first_row, '\t', fields);
    const std::size_t coordinates = 3 * trial.labels.size();
    const std::size_t lead = fields.size() >= coordinates + 2 ? 2 : 0;
    if (lead == 2) {
      layout.frame_column = 0;
      layout.time_column = 1;
    }
    for (std::size_t m = 0; m < trial.labels.size(); ++m) {
      layout.xyz.push_back({lead + 3 * m, lead + 3 * m + 1, lead + 3 * m + 2});
    }
  }
  Result<detail::TableRows> rows =
      detail::parse_table(text, data_start, lines_before_data, layout, false, name);
  if (!rows) return rows.error();
  const double time_rate = detail::uniform_rate(rows->times);
  detail::store_rows(std::move(rows).value(), trial);
  const std::optional<double> frequency = detail::parse_double(value("FREQUENCY"));
  trial.rate_hz = frequency && *frequency > 0.0 ? *frequency
                  : time_rate > 0.0             ? time_rate
                                                : options.fallback_rate_hz;
  trial.units = "mm";
  trial.source_format = std::string(kQtmTsvFormat);
  return trial;
}

}  // namespace

Result<Trial> parse_qtm_tsv(std::string_view text, std::string_view source_name,
                            const ReadOptions& options) {
  return detail::parse_guarded(source_name, "the QTM TSV",
                               [&] { return parse_unchecked(text, source_name, options); });
}

namespace detail {

Result<std::string> encode_qtm_tsv_header(const Trial& layout, std::string_view source_name,
                                          std::int64_t frames, int count_width) {
  const Trial& trial = layout;
  // QTM's 3D TSV holds millimetres: positions in another known unit are converted.
  const std::optional<double> mm = millimetres_per_unit(trial.units);
  if (!trial.units.empty() && !mm) {
    return io_error(source_name, "cannot write QTM TSV: unknown length unit " +
                                     detail::quote_field(trial.units) + " (QTM's TSV holds mm)");
  }
  if (!(trial.rate_hz > 0.0) || !std::isfinite(trial.rate_hz)) {
    return io_error(source_name, "cannot write QTM TSV: the trial states no frame rate");
  }
  for (const std::string& label : trial.labels) {
    if (label.empty() || label.find_first_of("\t\r\n") != std::string::npos ||
        detail::trim(label) != label) {
      return io_error(source_name, "cannot write QTM TSV: label " + detail::quote_field(label) +
                                       " is empty, padded, or contains a tab or line break");
    }
  }
  std::string out = "FILE_VERSION\t2.0.0\nNO_OF_FRAMES\t";
  const std::string digits = std::to_string(frames);
  if (static_cast<int>(digits.size()) < count_width) {
    out.append(static_cast<std::size_t>(count_width) - digits.size(), '0');
  }
  out += digits;
  out += "\nNO_OF_CAMERAS\t0\nNO_OF_MARKERS\t";
  detail::append_integer(out, trial.marker_count());
  out += "\nFREQUENCY\t";
  detail::append_double(out, trial.rate_hz);
  out += "\nNO_OF_ANALOG\t0\nANALOG_FREQUENCY\t0\nDESCRIPTION\t--\nDATA_INCLUDED\t3D\nMARKER_NAMES";
  for (const std::string& label : trial.labels) out += "\t" + label;
  out += "\nFrame\tTime";
  for (const std::string& label : trial.labels) {
    out += "\t" + label + " X\t" + label + " Y\t" + label + " Z";
  }
  out += '\n';
  return out;
}

void append_qtm_tsv_rows(const Trial& rows, std::int64_t index_offset, std::string& out) {
  const Trial& trial = rows;
  const double scale = millimetres_per_unit(trial.units).value_or(1.0);
  for (std::ptrdiff_t f = 0; f < trial.frame_count(); ++f) {
    const std::int64_t index = index_offset + f;
    detail::append_integer(out, trial.first_frame + index);
    out += '\t';
    detail::append_double(out, static_cast<double>(index) / trial.rate_hz);
    for (std::ptrdiff_t m = 0; m < trial.marker_count(); ++m) {
      const bool present = engine::marker_observed(trial.positions, f, m);
      for (int axis = 0; axis < 3; ++axis) {
        out += '\t';
        if (present) detail::append_double(out, trial.positions(f, 3 * m + axis) * scale);
      }
    }
    out += '\n';
  }
}

}  // namespace detail

Result<std::string> encode_qtm_tsv(const Trial& trial, std::string_view source_name) {
  if (const Expected<void, Error> shape = check_shape(trial); !shape) {
    return io_error(source_name, "cannot write QTM TSV: " + shape.error().message);
  }
  Result<std::string> out =
      detail::encode_qtm_tsv_header(trial, source_name, trial.frame_count(), 0);
  if (!out) return out.error();
  detail::append_qtm_tsv_rows(trial, 0, out.value());
  return out;
}

}  // namespace markerfill::formats
