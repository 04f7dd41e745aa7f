#include "lab_table.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "text_fields.hpp"

namespace markerfill::formats::detail {

Result<TableRows> parse_table(std::string_view text, std::size_t offset, std::size_t lines_before,
                              const TableLayout& layout, bool stop_at_blank,
                              std::string_view name) {
  TableRows out;
  const std::size_t markers = layout.xyz.size();
  std::size_t needed = 0;
  for (const auto& xyz : layout.xyz) {
    for (std::size_t c : xyz) needed = std::max(needed, c + 1);
  }
  if (layout.frame_column != kNoColumn) needed = std::max(needed, layout.frame_column + 1);
  if (layout.time_column != kNoColumn) needed = std::max(needed, layout.time_column + 1);
  LineReader lines(text.substr(offset), lines_before);
  std::string_view line;
  std::vector<std::string_view> fields;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  out.end_offset = text.size();
  while (true) {
    const std::size_t line_start = offset + lines.position();
    if (!lines.next(line)) break;
    const std::string at = "line " + std::to_string(lines.line_number()) + ": ";
    split(line, layout.separator, fields);
    bool blank = true;
    for (std::string_view f : fields) blank = blank && is_blank(f);
    if (blank) {
      if (stop_at_blank) {
        out.end_offset = line_start;
        break;
      }
      continue;
    }
    if (fields.size() < needed) {
      return io_error(name, at + "expected at least " + std::to_string(needed) + " fields, found " +
                                std::to_string(fields.size()));
    }
    if (layout.frame_column != kNoColumn) {
      const std::optional<std::int64_t> frame = parse_integer(fields[layout.frame_column]);
      if (!frame) {
        return io_error(
            name, at + "frame is not an integer: " + quote_field(fields[layout.frame_column]));
      }
      if (!out.first_frame) out.first_frame = *frame;
    }
    if (layout.time_column != kNoColumn) {
      const std::optional<double> time = parse_double(fields[layout.time_column]);
      if (!time) {
        return io_error(name,
                        at + "time is not a number: " + quote_field(fields[layout.time_column]));
      }
      out.times.push_back(*time);
    }
    for (std::size_t m = 0; m < markers; ++m) {
      double xyz[3];
      bool missing = false;
      for (std::size_t axis = 0; axis < 3; ++axis) {
        const std::string_view field = fields[layout.xyz[m][axis]];
        if (layout.null_is_missing && iequals(trim(field), "null")) {
          xyz[axis] = nan;
        } else if (parse_coordinate(field, xyz[axis]) == CoordinateField::invalid) {
          return io_error(name, at + "field " + std::to_string(layout.xyz[m][axis] + 1) +
                                    " is not a number: " + quote_field(field));
        }
        missing = missing || !std::isfinite(xyz[axis]);
      }
      if (layout.zero_is_missing && xyz[0] == 0.0 && xyz[1] == 0.0 && xyz[2] == 0.0) {
        missing = true;
      }
      for (std::size_t axis = 0; axis < 3; ++axis) {
        out.values.push_back(missing ? nan : xyz[axis]);
      }
    }
    ++out.rows;
  }
  return out;
}

void store_rows(TableRows&& rows, Trial& trial) {
  const auto frames = static_cast<std::ptrdiff_t>(rows.rows);
  const auto columns = static_cast<std::ptrdiff_t>(3 * trial.labels.size());
  trial.positions.resize(frames, columns);
  for (std::ptrdiff_t f = 0; f < frames; ++f) {
    for (std::ptrdiff_t c = 0; c < columns; ++c) {
      trial.positions(f, c) = rows.values[static_cast<std::size_t>(f * columns + c)];
    }
  }
  if (rows.first_frame) trial.first_frame = *rows.first_frame;
}

double uniform_rate(const std::vector<double>& times) {
  if (times.size() < 2) return 0.0;
  const double step = (times.back() - times.front()) / static_cast<double>(times.size() - 1);
  if (!std::isfinite(step) || step <= 0.0) return 0.0;
  for (std::size_t i = 0; i < times.size(); ++i) {
    const double expected = times.front() + static_cast<double>(i) * step;
    if (!std::isfinite(times[i]) || std::abs(times[i] - expected) > 1e-3 * step) return 0.0;
  }
  // Printed times carry few digits: snap to a micro-hertz grid when within rounding of it.
  const double rate = 1.0 / step;
  const double snapped = std::round(rate * 1e6) / 1e6;
  return std::abs(snapped - rate) <= 1e-6 * rate ? snapped : rate;
}

}  // namespace markerfill::formats::detail
