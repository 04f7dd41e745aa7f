#include <algorithm>
#include <cmath>
#include <exception>
#include <limits>
#include <new>
#include <vector>

#include "lab_table.hpp"
#include "markerfill/formats/lab_exports.hpp"
#include "text_fields.hpp"

namespace markerfill::formats {

namespace {

std::string at_line(std::size_t line) {
  return "line " + std::to_string(line) + ": ";
}

bool only_first_field(const std::vector<std::string_view>& fields, std::string_view word) {
  if (fields.empty() || !detail::iequals(detail::trim(fields[0]), word)) return false;
  for (std::size_t i = 1; i < fields.size(); ++i) {
    if (!detail::is_blank(fields[i])) return false;
  }
  return true;
}

Result<Trial> parse_unchecked(std::string_view text, std::string_view name,
                              const ReadOptions& options) {
  if (text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);
  detail::LineReader lines(text);
  std::string_view line;
  std::vector<std::string_view> fields;
  bool found = false;
  while (lines.next(line)) {
    detail::split(line, ',', fields);
    if (only_first_field(fields, "Trajectories")) {
      found = true;
      break;
    }
  }
  if (!found) return io_error(name, "no Trajectories section (a Vicon Nexus CSV export)");
  // The rate line, the names row, the column titles row, the units row.
  std::string_view rate_line, names_line, titles_line, units_line;
  if (!lines.next(rate_line) || !lines.next(names_line) || !lines.next(titles_line) ||
      !lines.next(units_line)) {
    return io_error(name, at_line(lines.line_number()) + "the Trajectories header ends early");
  }
  const std::size_t units_line_number = lines.line_number();
  Trial trial;
  detail::split(rate_line, ',', fields);
  const std::optional<double> rate = detail::parse_double(fields.empty() ? "" : fields[0]);
  if (!rate || !(*rate > 0.0)) {
    return io_error(name,
                    at_line(units_line_number - 3) + "the Trajectories rate is not a " +
                        "positive number: " + detail::quote_field(fields.empty() ? "" : fields[0]));
  }
  trial.rate_hz = *rate;
  std::vector<std::string_view> names;
  detail::split(names_line, ',', names);
  std::vector<std::string_view> titles;
  detail::split(titles_line, ',', titles);
  std::vector<std::string_view> units;
  detail::split(units_line, ',', units);
  if (titles.size() < 2 || !detail::iequals(detail::trim(titles[0]), "Frame") ||
      !detail::iequals(detail::trim(titles[1]), "Sub Frame")) {
    return io_error(name,
                    at_line(units_line_number - 1) + "expected \"Frame,Sub Frame,X,Y,Z,...\"");
  }
  detail::TableLayout layout;
  layout.frame_column = 0;
  std::string unit;
  // Each marker's columns run from its name to the next name; X, Y and Z among them.
  std::size_t c = 2;
  while (c < titles.size()) {
    const std::string_view label = c < names.size() ? detail::trim(names[c]) : "";
    if (label.empty()) {
      if (detail::is_blank(titles[c])) {
        ++c;
        continue;
      }
      return io_error(name, at_line(units_line_number - 2) + "column " + std::to_string(c + 1) +
                                " has no marker name");
    }
    std::size_t end = c + 1;
    while (end < titles.size() && (end >= names.size() || detail::is_blank(names[end]))) ++end;
    std::array<std::size_t, 3> xyz{detail::kNoColumn, detail::kNoColumn, detail::kNoColumn};
    for (std::size_t k = c; k < end; ++k) {
      const std::string_view title = detail::trim(titles[k]);
      for (std::size_t axis = 0; axis < 3; ++axis) {
        if (title.size() == 1 && (title[0] == "XYZ"[axis] || title[0] == "xyz"[axis]) &&
            xyz[axis] == detail::kNoColumn) {
          xyz[axis] = k;
        }
      }
    }
    if (xyz[0] == detail::kNoColumn || xyz[1] == detail::kNoColumn || xyz[2] == detail::kNoColumn) {
      return io_error(name, at_line(units_line_number - 1) + "marker " +
                                detail::quote_field(label) + " has no X, Y and Z columns");
    }
    for (std::size_t axis = 0; axis < 3; ++axis) {
      const std::string_view u = xyz[axis] < units.size() ? detail::trim(units[xyz[axis]]) : "";
      if (unit.empty()) {
        unit = std::string(u);
      } else if (!u.empty() && u != unit) {
        return io_error(name, at_line(units_line_number) + "mixed units " +
                                  detail::quote_field(unit) + " and " + detail::quote_field(u));
      }
    }
    trial.labels.emplace_back(label);
    layout.xyz.push_back(xyz);
    c = end;
  }
  Result<detail::TableRows> rows =
      detail::parse_table(text, lines.position(), units_line_number, layout, true, name);
  if (!rows) return rows.error();
  detail::store_rows(std::move(rows).value(), trial);
  trial.units = unit.empty() ? options.fallback_units : unit;
  trial.source_format = std::string(kNexusCsvFormat);
  return trial;
}

}  // namespace

Result<Trial> parse_nexus_csv(std::string_view text, std::string_view source_name,
                              const ReadOptions& options) {
  return detail::parse_guarded(source_name, "the Nexus CSV",
                               [&] { return parse_unchecked(text, source_name, options); });
}

Result<std::string> encode_nexus_csv(const Trial& trial, std::string_view source_name) {
  if (const Expected<void, Error> shape = check_shape(trial); !shape) {
    return io_error(source_name, "cannot write Nexus CSV: " + shape.error().message);
  }
  if (!(trial.rate_hz > 0.0) || !std::isfinite(trial.rate_hz)) {
    return io_error(source_name, "cannot write Nexus CSV: the trial states no frame rate");
  }
  for (const std::string& label : trial.labels) {
    if (label.empty() || label.find_first_of(",\"\r\n") != std::string::npos ||
        detail::trim(label) != label) {
      return io_error(source_name,
                      "cannot write Nexus CSV: label " + detail::quote_field(label) +
                          " is empty, padded, or contains a comma, quote or line break");
    }
  }
  const std::string unit = trial.units.empty() ? "mm" : trial.units;
  if (unit.find_first_of(",\r\n") != std::string::npos) {
    return io_error(source_name, "cannot write Nexus CSV: the unit contains a comma or line break");
  }
  std::string out = "Trajectories\n";
  detail::append_double(out, trial.rate_hz);
  out += "\n,";
  for (const std::string& label : trial.labels) out += "," + label + ",,";
  out += "\nFrame,Sub Frame";
  for (std::size_t m = 0; m < trial.labels.size(); ++m) out += ",X,Y,Z";
  out += "\n,";
  for (std::size_t m = 0; m < trial.labels.size(); ++m) {
    out += "," + unit + "," + unit + "," + unit;
  }
  out += '\n';
  const std::ptrdiff_t markers = trial.marker_count();
  for (std::ptrdiff_t f = 0; f < trial.frame_count(); ++f) {
    detail::append_integer(out, trial.first_frame + f);
    out += ",0";
    for (std::ptrdiff_t m = 0; m < markers; ++m) {
      const bool present = engine::marker_observed(trial.positions, f, m);
      for (int axis = 0; axis < 3; ++axis) {
        out += ',';
        if (present) detail::append_double(out, trial.positions(f, 3 * m + axis));
      }
    }
    out += '\n';
  }
  return out;
}

}  // namespace markerfill::formats
