#include "markerfill/formats/trc.hpp"

#include <algorithm>
#include <cmath>
#include <exception>
#include <limits>
#include <new>
#include <optional>
#include <vector>

#include "file_io.hpp"
#include "text_encoders.hpp"
#include "text_fields.hpp"

namespace markerfill::formats {

namespace {

using detail::CoordinateField;

std::string at_line(std::size_t line) {
  return "line " + std::to_string(line) + ": ";
}

struct TrcHeader {
  std::optional<double> data_rate;
  std::optional<double> camera_rate;
  std::optional<std::int64_t> frames;
  std::optional<std::int64_t> markers;
  std::string units;
  std::optional<double> orig_data_rate;
  std::optional<std::int64_t> orig_start_frame;
  std::optional<std::int64_t> orig_frames;
};

Result<TrcHeader> parse_header_values(std::string_view keys_line, std::string_view values_line,
                                      std::string_view name) {
  std::vector<std::string_view> keys;
  std::vector<std::string_view> values;
  detail::split_whitespace(keys_line, keys);
  detail::split_whitespace(values_line, values);
  if (keys.size() != values.size()) {
    return io_error(name, "header line 2 names " + std::to_string(keys.size()) +
                              " fields but line 3 has " + std::to_string(values.size()) +
                              " values");
  }
  TrcHeader header;
  for (std::size_t i = 0; i < keys.size(); ++i) {
    const std::string_view key = keys[i];
    const std::string_view value = values[i];
    auto bad = [&](const char* what) {
      return io_error(name, at_line(3) + std::string(key) + " is not " + what + ": " +
                                detail::quote_field(value));
    };
    auto real = [&](std::optional<double>& out) {
      out = detail::parse_double(value);
      return out && std::isfinite(*out) && *out >= 0.0;
    };
    auto integer = [&](std::optional<std::int64_t>& out) {
      out = detail::parse_integer(value);
      return out.has_value();
    };
    if (detail::iequals(key, "DataRate")) {
      if (!real(header.data_rate)) return bad("a rate");
    } else if (detail::iequals(key, "CameraRate")) {
      if (!real(header.camera_rate)) return bad("a rate");
    } else if (detail::iequals(key, "NumFrames")) {
      if (!integer(header.frames) || *header.frames < 0) return bad("a frame count");
    } else if (detail::iequals(key, "NumMarkers")) {
      if (!integer(header.markers) || *header.markers < 0) return bad("a marker count");
    } else if (detail::iequals(key, "Units")) {
      header.units = std::string(value);
    } else if (detail::iequals(key, "OrigDataRate")) {
      if (!real(header.orig_data_rate)) return bad("a rate");
    } else if (detail::iequals(key, "OrigDataStartFrame")) {
      if (!integer(header.orig_start_frame)) return bad("a frame number");
    } else if (detail::iequals(key, "OrigNumFrames")) {
      if (!integer(header.orig_frames)) return bad("a frame count");
    }
  }
  if (!header.frames) {
    return io_error(name, "header has no NumFrames");
  }
  if (!header.markers) {
    return io_error(name, "header has no NumMarkers");
  }
  return header;
}

std::string describe(const TrcHeader& header) {
  std::string out = "TRC";
  auto add = [&](const char* key, double value) {
    out += out.size() == 3 ? " (" : ", ";
    out += key;
    out += ' ';
    detail::append_double(out, value);
  };
  if (header.camera_rate) add("CameraRate", *header.camera_rate);
  if (header.orig_data_rate) add("OrigDataRate", *header.orig_data_rate);
  if (header.orig_start_frame)
    add("OrigDataStartFrame", static_cast<double>(*header.orig_start_frame));
  if (header.orig_frames) add("OrigNumFrames", static_cast<double>(*header.orig_frames));
  if (out.size() > 3) out += ')';
  return out;
}

Result<Trial> parse_trc_unchecked(std::string_view text, std::string_view name,
                                  const ReadOptions& options) {
  if (text.empty()) {
    return io_error(name, "empty file");
  }
  // A UTF-8 byte order mark is not part of the first field.
  if (text.size() >= 3 && text.substr(0, 3) == "\xEF\xBB\xBF") {
    text.remove_prefix(3);
  }
  detail::LineReader lines(text);
  std::string_view header_lines[5];
  for (int i = 0; i < 5; ++i) {
    if (!lines.next(header_lines[i])) {
      return io_error(name,
                      "truncated header: expected 5 header lines, found " + std::to_string(i));
    }
  }
  if (!detail::iequals(detail::trim(header_lines[0]).substr(0, 12), "PathFileType")) {
    return io_error(name, "not a TRC file (line 1 does not start with PathFileType)");
  }
  Result<TrcHeader> parsed_header = parse_header_values(header_lines[1], header_lines[2], name);
  if (!parsed_header) {
    return parsed_header.error();
  }
  const TrcHeader& header = parsed_header.value();

  std::vector<std::string_view> fields;
  detail::split(header_lines[3], '\t', fields);
  if (fields.size() < 2 || !detail::iequals(detail::trim(fields[0]), "Frame#")) {
    return io_error(name, at_line(4) + "expected 'Frame#' and 'Time' column titles");
  }
  Trial trial;
  for (std::size_t i = 2; i < fields.size(); ++i) {
    const std::string_view label = detail::trim(fields[i]);
    if (!label.empty()) {
      trial.labels.emplace_back(label);
    }
  }
  if (static_cast<std::int64_t>(trial.labels.size()) != *header.markers) {
    return io_error(name, at_line(4) + "found " + std::to_string(trial.labels.size()) +
                              " marker labels but NumMarkers is " +
                              std::to_string(*header.markers));
  }
  const std::size_t markers = trial.labels.size();
  const std::size_t expected_fields = 2 + 3 * markers;
  detail::split_whitespace(header_lines[4], fields);
  if (fields.size() != 3 * markers) {
    return io_error(name, at_line(5) + "expected " + std::to_string(3 * markers) +
                              " coordinate titles (X1 Y1 Z1 ...), found " +
                              std::to_string(fields.size()));
  }

  // Rows are bounded by NumFrames, the line count and (each row has 3·markers + 1 tabs) the
  // text size; reserving that much never exceeds a small multiple of the input size.
  const std::size_t row_estimate =
      std::min({static_cast<std::size_t>(*header.frames), detail::count_lines(text),
                text.size() / (3 * markers + 2) + 1});
  std::vector<double> values;
  values.reserve(row_estimate * 3 * markers);
  std::vector<double> times;
  times.reserve(row_estimate);
  std::int64_t first_frame = 1;
  std::size_t rows = 0;
  std::string_view line;
  while (lines.next(line)) {
    if (detail::is_blank(line)) {
      continue;
    }
    const std::size_t line_number = lines.line_number();
    if (line.find('\t') != std::string_view::npos) {
      detail::split(line, '\t', fields);
    } else {
      detail::split_whitespace(line, fields);
    }
    while (fields.size() > expected_fields && detail::is_blank(fields.back())) {
      fields.pop_back();
    }
    if (fields.size() != expected_fields) {
      return io_error(name, at_line(line_number) + "expected " + std::to_string(expected_fields) +
                                " fields (Frame#, Time, 3 per marker), found " +
                                std::to_string(fields.size()));
    }
    const std::optional<std::int64_t> frame = detail::parse_integer(fields[0]);
    if (!frame) {
      return io_error(name, at_line(line_number) + "frame number is not an integer: " +
                                detail::quote_field(fields[0]));
    }
    const std::optional<double> time =
        detail::is_blank(fields[1])
            ? std::optional<double>(std::numeric_limits<double>::quiet_NaN())
            : detail::parse_double(fields[1]);
    if (!time) {
      return io_error(
          name, at_line(line_number) + "time is not a number: " + detail::quote_field(fields[1]));
    }
    times.push_back(*time);
    if (rows == 0) {
      first_frame = *frame;
    }
    for (std::size_t m = 0; m < markers; ++m) {
      double xyz[3];
      bool missing = false;
      for (std::size_t axis = 0; axis < 3; ++axis) {
        const std::size_t column = 2 + 3 * m + axis;
        const CoordinateField kind = detail::parse_coordinate(fields[column], xyz[axis]);
        if (kind == CoordinateField::invalid) {
          return io_error(name, at_line(line_number) + "field " + std::to_string(column + 1) +
                                    " is not a number: " + detail::quote_field(fields[column]));
        }
        missing = missing || kind == CoordinateField::missing || !std::isfinite(xyz[axis]);
      }
      missing = missing || (xyz[0] == 0.0 && xyz[1] == 0.0 && xyz[2] == 0.0);
      for (double v : xyz) {
        values.push_back(missing ? std::numeric_limits<double>::quiet_NaN() : v);
      }
    }
    ++rows;
  }
  if (static_cast<std::int64_t>(rows) != *header.frames) {
    return io_error(name, "NumFrames is " + std::to_string(*header.frames) + " but the file has " +
                              std::to_string(rows) + " data rows");
  }

  trial.positions.resize(static_cast<std::ptrdiff_t>(rows),
                         static_cast<std::ptrdiff_t>(3 * markers));
  if (!values.empty()) {
    std::copy(values.begin(), values.end(), trial.positions.data());
  }
  trial.first_frame = first_frame;
  trial.rate_hz = header.data_rate.value_or(0.0);
  if (trial.rate_hz == 0.0) {
    trial.rate_hz = options.fallback_rate_hz;
  }
  trial.units = header.units.empty() ? options.fallback_units : header.units;
  trial.source_format = describe(header);
  if (std::any_of(times.begin(), times.end(), [](double t) { return !std::isnan(t); })) {
    trial.time_s = std::move(times);
  }
  trial.trc_origin = Trial::TrcOrigin{header.camera_rate, header.orig_data_rate,
                                      header.orig_start_frame, header.orig_frames};
  return trial;
}

}  // namespace

Result<Trial> parse_trc(std::string_view text, std::string_view source_name,
                        const ReadOptions& options) {
  try {
    return parse_trc_unchecked(text, source_name, options);
  } catch (const std::bad_alloc&) {
    return io_error(source_name, "out of memory while reading the TRC data");
  } catch (const std::exception& e) {
    return io_error(source_name, std::string("unexpected error: ") + e.what());
  } catch (...) {
    return io_error(source_name, "unexpected error");
  }
}

Result<Trial> read_trc(const std::filesystem::path& path, const ReadOptions& options) {
  Result<std::string> text = detail::read_file_text(path);
  if (!text) {
    return text.error();
  }
  return parse_trc(text.value(), path.string(), options);
}

namespace {

bool has_separator(std::string_view text) {
  return text.find_first_of("\t\r\n") != std::string_view::npos;
}

// Appends `value`, zero-padded to `width` digits.
void append_count(std::string& out, std::int64_t value, int width) {
  const std::string digits = std::to_string(value);
  if (static_cast<int>(digits.size()) < width) {
    out.append(static_cast<std::size_t>(width) - digits.size(), '0');
  }
  out += digits;
}

}  // namespace

namespace detail {

Result<std::string> encode_trc_header(const Trial& layout, std::string_view file_name,
                                      std::string_view source, std::int64_t frames,
                                      int count_width) {
  const Trial& trial = layout;
  if (trial.units.empty()) {
    return io_error(source, "cannot write TRC: the trial has no length unit (TRC needs one)");
  }
  if (trial.units.find_first_of(" \t\r\n") != std::string::npos) {
    return io_error(source, "cannot write TRC: unit name contains white space");
  }
  if (!std::isfinite(trial.rate_hz) || trial.rate_hz < 0.0) {
    return io_error(source, "cannot write TRC: invalid rate");
  }
  for (const std::string& label : trial.labels) {
    if (detail::trim(label).empty() || has_separator(label) || detail::trim(label) != label) {
      return io_error(source, "cannot write TRC: label " + detail::quote_field(label) +
                                  " is empty, padded, or contains a tab or line break");
    }
  }
  const std::ptrdiff_t markers = trial.marker_count();
  if (trial.first_frame > std::numeric_limits<std::int64_t>::max() - frames) {
    return io_error(source, "cannot write TRC: frame numbers overflow");
  }
  std::string display_name(file_name);
  for (char& c : display_name) {
    if (c == '\t' || c == '\r' || c == '\n') c = ' ';
  }

  std::string out;
  out += "PathFileType\t4\t(X/Y/Z)\t" + display_name + "\n";
  out +=
      "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\t"
      "OrigNumFrames\n";
  // The input's own origin values where it gave them (a TRC read earlier), else this trial's.
  const Trial::TrcOrigin& origin = trial.trc_origin;
  detail::append_double(out, trial.rate_hz);
  out += '\t';
  detail::append_double(out, origin.camera_rate_hz.value_or(trial.rate_hz));
  out += '\t';
  append_count(out, frames, count_width);
  out += '\t';
  detail::append_integer(out, markers);
  out += '\t' + trial.units + '\t';
  detail::append_double(out, origin.orig_data_rate_hz.value_or(trial.rate_hz));
  out += '\t';
  detail::append_integer(out, origin.orig_data_start_frame.value_or(trial.first_frame));
  out += '\t';
  if (origin.orig_frame_count) {
    detail::append_integer(out, *origin.orig_frame_count);
  } else {
    append_count(out, frames, count_width);
  }
  out += "\nFrame#\tTime";
  for (const std::string& label : trial.labels) {
    out += '\t' + label + "\t\t";
  }
  out += "\n\t";
  for (std::ptrdiff_t m = 1; m <= markers; ++m) {
    const std::string n = std::to_string(m);
    out += "\tX" + n + "\tY" + n + "\tZ" + n;
  }
  out += "\n\n";
  return out;
}

void append_trc_rows(const Trial& rows, std::int64_t index_offset, std::string& out) {
  const Trial& trial = rows;
  const std::ptrdiff_t frames = trial.positions.rows();
  const std::ptrdiff_t markers = trial.marker_count();
  out.reserve(out.size() + static_cast<std::size_t>(frames * (markers * 3 * 12 + 24)));
  const bool with_times = trial.time_s.size() == static_cast<std::size_t>(frames);
  for (std::ptrdiff_t f = 0; f < frames; ++f) {
    const std::int64_t index = index_offset + f;
    detail::append_integer(out, trial.first_frame + index);
    out += '\t';
    if (with_times) {
      const double time = trial.time_s[static_cast<std::size_t>(f)];
      if (!std::isnan(time)) detail::append_double(out, time);
    } else if (trial.rate_hz > 0.0) {
      detail::append_double(out, static_cast<double>(index) / trial.rate_hz);
    }
    for (std::ptrdiff_t m = 0; m < markers; ++m) {
      const bool present = engine::marker_observed(trial.positions, f, m);
      for (int axis = 0; axis < 3; ++axis) {
        out += '\t';
        if (present) {
          detail::append_double(out, trial.positions(f, 3 * m + axis));
        }
      }
    }
    out += '\n';
  }
}

}  // namespace detail

namespace {

// `file_name` goes into the PathFileType line, `source` into error messages.
Result<std::string> encode_trc_unchecked(const Trial& trial, std::string_view file_name,
                                         std::string_view source) {
  if (const Expected<void, Error> shape = check_shape(trial); !shape) {
    return io_error(source, "cannot write TRC: " + shape.error().message);
  }
  Result<std::string> out =
      detail::encode_trc_header(trial, file_name, source, trial.positions.rows(), 0);
  if (!out) return out.error();
  detail::append_trc_rows(trial, 0, out.value());
  return out;
}

}  // namespace

Result<std::string> encode_trc(const Trial& trial, std::string_view file_name) {
  try {
    return encode_trc_unchecked(trial, file_name, file_name);
  } catch (const std::bad_alloc&) {
    return io_error(file_name, "out of memory while encoding TRC");
  } catch (const std::exception& e) {
    return io_error(file_name, std::string("unexpected error: ") + e.what());
  }
}

Result<void> write_trc(const std::filesystem::path& path, const Trial& trial) {
  Result<std::string> text = [&]() -> Result<std::string> {
    try {
      return encode_trc_unchecked(trial, path.filename().string(), path.string());
    } catch (const std::bad_alloc&) {
      return io_error(path.string(), "out of memory while encoding TRC");
    }
  }();
  if (!text) {
    return text.error();
  }
  return detail::write_file(path, text.value());
}

}  // namespace markerfill::formats
