#include <algorithm>
#include <cmath>
#include <exception>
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

// The row's label: "Type", "Name", "ID" stand in the second column (the first in some exports).
std::string_view row_label(const std::vector<std::string_view>& fields) {
  if (fields.size() > 1 && !detail::is_blank(fields[1])) return detail::trim(fields[1]);
  return fields.empty() ? std::string_view() : detail::trim(fields[0]);
}

Result<Trial> parse_unchecked(std::string_view text, std::string_view name,
                              const ReadOptions& options) {
  if (text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);
  detail::LineReader lines(text);
  std::string_view line;
  std::vector<std::string_view> fields;
  if (!lines.next(line)) return io_error(name, "empty file");
  detail::split(line, ',', fields);
  if (fields.empty() || !detail::iequals(detail::trim(fields[0]), "Format Version")) {
    return io_error(name, "the first line does not start with \"Format Version\" (a Motive CSV)");
  }
  std::string capture_rate, export_rate, length_units;
  for (std::size_t i = 0; i + 1 < fields.size(); i += 2) {
    const std::string_view key = detail::trim(fields[i]);
    const std::string_view value = detail::trim(fields[i + 1]);
    if (detail::iequals(key, "Capture Frame Rate")) capture_rate = value;
    if (detail::iequals(key, "Export Frame Rate")) export_rate = value;
    if (detail::iequals(key, "Length Units")) length_units = value;
  }
  std::vector<std::string> types, names, quantities;
  std::vector<std::string_view> titles;
  std::vector<std::string> previous;  // the row before the column titles: quantities
  bool found_titles = false;
  while (lines.next(line)) {
    detail::split(line, ',', fields);
    if (!fields.empty() && detail::iequals(detail::trim(fields[0]), "Frame")) {
      titles = fields;
      found_titles = true;
      break;
    }
    const std::string_view label = row_label(fields);
    std::vector<std::string> copy(fields.begin(), fields.end());
    for (std::string& f : copy) f = std::string(detail::trim(f));
    if (detail::iequals(label, "Type")) {
      types = copy;
    } else if (detail::iequals(label, "Name")) {
      names = copy;
    }
    previous = std::move(copy);
  }
  if (!found_titles) return io_error(name, "no \"Frame,Time (Seconds),...\" row");
  const std::size_t titles_line = lines.line_number();
  if (types.empty() || names.empty()) {
    return io_error(name, at_line(titles_line) + "no Type / Name rows above the column titles");
  }
  quantities = previous;
  detail::TableLayout layout;
  layout.frame_column = 0;
  if (titles.size() > 1 && detail::iends_with(detail::trim(titles[1]), ")") &&
      detail::iequals(detail::trim(titles[1]).substr(0, 4), "Time")) {
    layout.time_column = 1;
  }
  Trial trial;
  const auto at = [](const std::vector<std::string>& row, std::size_t c) -> std::string_view {
    return c < row.size() ? std::string_view(row[c]) : std::string_view();
  };
  for (std::size_t c = 2; c + 2 < titles.size(); ++c) {
    if (!detail::iequals(at(types, c), "Marker") ||
        !detail::iequals(at(quantities, c), "Position") ||
        !detail::iequals(detail::trim(titles[c]), "X")) {
      continue;
    }
    const std::string_view label = at(names, c);
    if (label.empty() ||
        detail::iequals(label.substr(0, std::min<std::size_t>(9, label.size())), "Unlabeled")) {
      continue;
    }
    if (!detail::iequals(detail::trim(titles[c + 1]), "Y") ||
        !detail::iequals(detail::trim(titles[c + 2]), "Z") || at(names, c + 1) != label ||
        at(names, c + 2) != label) {
      return io_error(name, at_line(titles_line) + "marker " + detail::quote_field(label) +
                                " has no X, Y, Z position columns together");
    }
    trial.labels.emplace_back(label);
    layout.xyz.push_back({c, c + 1, c + 2});
    c += 2;
  }
  if (trial.labels.empty()) return io_error(name, "no labelled marker position columns");
  Result<detail::TableRows> rows =
      detail::parse_table(text, lines.position(), titles_line, layout, false, name);
  if (!rows) return rows.error();
  const double time_rate = detail::uniform_rate(rows->times);
  detail::store_rows(std::move(rows).value(), trial);
  const std::optional<double> exported = detail::parse_double(export_rate);
  const std::optional<double> captured = detail::parse_double(capture_rate);
  trial.rate_hz = exported && *exported > 0.0   ? *exported
                  : captured && *captured > 0.0 ? *captured
                  : time_rate > 0.0             ? time_rate
                                                : options.fallback_rate_hz;
  trial.units = length_units.empty() ? options.fallback_units : length_units;
  trial.source_format = std::string(kMotiveCsvFormat);
  return trial;
}

}  // namespace

Result<Trial> parse_motive_csv(std::string_view text, std::string_view source_name,
                               const ReadOptions& options) {
  return detail::parse_guarded(source_name, "the Motive CSV",
                               [&] { return parse_unchecked(text, source_name, options); });
}

}  // namespace markerfill::formats
