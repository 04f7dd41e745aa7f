#include "markerfill/formats/csv.hpp"

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <condition_variable>
#include <exception>
#include <limits>
#include <map>
#include <mutex>
#include <new>
#include <optional>
#include <thread>
#include <vector>

#include "file_io.hpp"
#include "text_fields.hpp"

namespace markerfill::formats {

namespace {

using detail::CoordinateField;
using engine::SampleState;

constexpr std::size_t kNone = static_cast<std::size_t>(-1);

std::string at_line(std::size_t line) {
  return "line " + std::to_string(line) + ": ";
}

std::string_view unquote(std::string_view field) {
  field = detail::trim(field);
  if (field.size() >= 2 && field.front() == '"' && field.back() == '"') {
    field = field.substr(1, field.size() - 2);
  }
  return field;
}

// Where each piece of a trial sits in a CSV row.
struct Layout {
  std::size_t column_count = 0;
  std::size_t frame_column = kNone;
  std::size_t time_column = kNone;
  std::vector<std::array<std::size_t, 3>> xyz;  // per marker
  std::vector<std::size_t> state;               // per marker, or empty
  std::vector<std::size_t> sd;                  // per marker, or empty
  std::vector<std::size_t> predictor;           // per marker, or empty
};

bool looks_numeric(std::string_view field) {
  const std::string_view token = unquote(field);
  return token.empty() || detail::parse_double(token).has_value();
}

std::optional<SampleState> parse_state(std::string_view text) {
  for (SampleState state : {SampleState::observed, SampleState::filled, SampleState::coasted,
                            SampleState::unfillable, SampleState::missing}) {
    if (detail::iequals(text, engine::to_string(state))) {
      return state;
    }
  }
  return std::nullopt;
}

// Assigns `<label><suffix>` columns to the markers with that label, in order of appearance.
Result<void> assign_extra_columns(const std::vector<std::pair<std::string, std::size_t>>& extra,
                                  const std::vector<std::string>& labels, const char* suffix,
                                  std::vector<std::size_t>& out, std::string_view name) {
  if (extra.empty()) {
    return {};
  }
  std::map<std::string, std::vector<std::size_t>> markers_by_label;
  for (std::size_t m = 0; m < labels.size(); ++m) {
    markers_by_label[labels[m]].push_back(m);
  }
  std::map<std::string, std::size_t> used;
  out.assign(labels.size(), kNone);
  for (const auto& [label, column] : extra) {
    const auto found = markers_by_label.find(label);
    std::size_t& k = used[label];
    if (found == markers_by_label.end() || k >= found->second.size()) {
      return io_error(name, at_line(1) + "column " + std::to_string(column + 1) + " " +
                                detail::quote_field(label + suffix) +
                                " has no matching _x/_y/_z columns");
    }
    out[found->second[k]] = column;
    ++k;
  }
  for (std::size_t m = 0; m < labels.size(); ++m) {
    if (out[m] == kNone) {
      return io_error(name, at_line(1) + "marker " + detail::quote_field(labels[m]) + " has no " +
                                suffix + " column while other markers do");
    }
  }
  return {};
}

Result<Layout> header_layout(const std::vector<std::string_view>& fields,
                             std::vector<std::string>& labels, std::string_view name) {
  Layout layout;
  layout.column_count = fields.size();
  std::vector<std::string> titles;
  titles.reserve(fields.size());
  for (std::string_view field : fields) {
    titles.emplace_back(unquote(field));
  }
  std::size_t i = 0;
  if (i < titles.size() &&
      (detail::iequals(titles[i], "frame") || detail::iequals(titles[i], "frame#"))) {
    layout.frame_column = i++;
  }
  if (i < titles.size() && detail::iequals(titles[i], "time")) {
    layout.time_column = i++;
  }
  std::vector<std::pair<std::string, std::size_t>> state_columns;
  std::vector<std::pair<std::string, std::size_t>> sd_columns;
  std::vector<std::pair<std::string, std::size_t>> predictor_columns;
  while (i < titles.size()) {
    const std::string& title = titles[i];
    if (detail::iends_with(title, "_x")) {
      const std::string label = title.substr(0, title.size() - 2);
      if (i + 2 >= titles.size() || !detail::iends_with(titles[i + 1], "_y") ||
          !detail::iends_with(titles[i + 2], "_z") ||
          titles[i + 1].substr(0, titles[i + 1].size() - 2) != label ||
          titles[i + 2].substr(0, titles[i + 2].size() - 2) != label) {
        return io_error(name, at_line(1) + "column " + std::to_string(i + 1) + " " +
                                  detail::quote_field(title) + " must be followed by " +
                                  detail::quote_field(label + "_y") + " and " +
                                  detail::quote_field(label + "_z"));
      }
      labels.push_back(label);
      layout.xyz.push_back({i, i + 1, i + 2});
      i += 3;
    } else if (detail::iends_with(title, "_state")) {
      state_columns.emplace_back(title.substr(0, title.size() - 6), i++);
    } else if (detail::iends_with(title, "_sd")) {
      sd_columns.emplace_back(title.substr(0, title.size() - 3), i++);
    } else if (detail::iends_with(title, "_predictor")) {
      predictor_columns.emplace_back(title.substr(0, title.size() - 10), i++);
    } else {
      return io_error(name,
                      at_line(1) + "unexpected column " + std::to_string(i + 1) + " " +
                          detail::quote_field(title) +
                          " (expected frame, time, <label>_x/_y/_z, _state, _sd or _predictor)");
    }
  }
  if (Result<void> r = assign_extra_columns(state_columns, labels, "_state", layout.state, name);
      !r) {
    return r.error();
  }
  if (Result<void> r = assign_extra_columns(sd_columns, labels, "_sd", layout.sd, name); !r) {
    return r.error();
  }
  if (Result<void> r =
          assign_extra_columns(predictor_columns, labels, "_predictor", layout.predictor, name);
      !r) {
    return r.error();
  }
  return layout;
}

// Rate from a time column, when it is uniform; 0 otherwise.
double rate_from_times(const std::vector<double>& times) {
  if (times.size() < 2) {
    return 0.0;
  }
  const double span = times.back() - times.front();
  const double step = span / static_cast<double>(times.size() - 1);
  if (!std::isfinite(step) || step <= 0.0) {
    return 0.0;
  }
  for (std::size_t i = 0; i < times.size(); ++i) {
    const double expected = times.front() + static_cast<double>(i) * step;
    if (!std::isfinite(times[i]) || std::abs(times[i] - expected) > 1e-3 * step) {
      return 0.0;
    }
  }
  const double rate = 1.0 / step;
  // Times printed with limited digits give a rate a hair off the intended one; snap to a
  // micro-hertz grid when that is within rounding of it.
  const double snapped = std::round(rate * 1e6) / 1e6;
  return std::abs(snapped - rate) <= 1e-9 * rate ? snapped : rate;
}

// Rows of one piece of a CSV body, in order, or the first error in it.
struct RowBlock {
  // Where the block's rows go: at most capacity_rows rows of 3·markers positions (and markers
  // sd values when the file has them), written in place in the trial's matrices.
  double* values = nullptr;
  double* sd_values = nullptr;
  std::size_t capacity_rows = 0;
  std::vector<SampleState> states;
  std::vector<std::uint8_t> predictors;
  std::vector<double> times;
  std::int64_t first_frame = 1;
  std::size_t rows = 0;
  std::optional<IoError> error;
};

void parse_rows(std::string_view piece, std::size_t lines_before, const Layout& layout,
                std::size_t markers, std::string_view name, RowBlock& out) {
  detail::LineReader lines(piece, lines_before);
  const bool with_states = !layout.state.empty();
  const bool with_sd = !layout.sd.empty();
  const bool with_predictors = !layout.predictor.empty();
  const auto fail = [&](std::string_view where, std::string message) {
    out.error = io_error(where, std::move(message));
  };
  std::string_view line;
  std::vector<std::string_view> fields;
  while (lines.next(line)) {
    if (detail::is_blank(line)) {
      continue;
    }
    const std::size_t line_number = lines.line_number();
    // Never reached: the capacity is the piece's line count.
    if (out.rows == out.capacity_rows) return fail(name, at_line(line_number) + "too many rows");
    double* row_values = out.values + out.rows * 3 * markers;
    double* row_sd = with_sd ? out.sd_values + out.rows * markers : nullptr;
    detail::split(line, ',', fields);
    while (fields.size() > layout.column_count && detail::is_blank(fields.back())) {
      fields.pop_back();
    }
    if (fields.size() != layout.column_count) {
      return fail(name, at_line(line_number) + "expected " + std::to_string(layout.column_count) +
                            " fields, found " + std::to_string(fields.size()));
    }
    if (layout.frame_column != kNone) {
      const std::optional<std::int64_t> frame = detail::parse_integer(fields[layout.frame_column]);
      if (!frame) {
        return fail(name, at_line(line_number) + "frame is not an integer: " +
                              detail::quote_field(fields[layout.frame_column]));
      }
      if (out.rows == 0) {
        out.first_frame = *frame;
      }
    }
    if (layout.time_column != kNone) {
      const std::optional<double> time = detail::parse_double(fields[layout.time_column]);
      if (!time) {
        return fail(name, at_line(line_number) + "time is not a number: " +
                              detail::quote_field(fields[layout.time_column]));
      }
      out.times.push_back(*time);
    }
    for (std::size_t m = 0; m < markers; ++m) {
      double xyz[3];
      bool missing = false;
      for (std::size_t axis = 0; axis < 3; ++axis) {
        const std::size_t column = layout.xyz[m][axis];
        const CoordinateField kind = detail::parse_coordinate(fields[column], xyz[axis]);
        if (kind == CoordinateField::invalid) {
          return fail(name, at_line(line_number) + "field " + std::to_string(column + 1) +
                                " is not a number: " + detail::quote_field(fields[column]));
        }
        missing = missing || !std::isfinite(xyz[axis]);
      }
      for (std::size_t axis = 0; axis < 3; ++axis) {
        row_values[3 * m + axis] = missing ? std::numeric_limits<double>::quiet_NaN() : xyz[axis];
      }
      if (with_states) {
        const std::string_view text_state = detail::trim(fields[layout.state[m]]);
        const std::optional<SampleState> state = parse_state(text_state);
        if (!state) {
          return fail(name, at_line(line_number) + "field " + std::to_string(layout.state[m] + 1) +
                                " is not a sample state: " + detail::quote_field(text_state));
        }
        out.states.push_back(*state);
      }
      if (with_sd) {
        double sd = 0.0;
        if (detail::parse_coordinate(fields[layout.sd[m]], sd) == CoordinateField::invalid) {
          return fail(name, at_line(line_number) + "field " + std::to_string(layout.sd[m] + 1) +
                                " is not a number: " + detail::quote_field(fields[layout.sd[m]]));
        }
        row_sd[m] = sd;
      }
      if (with_predictors) {
        const std::string_view text_predictor = detail::trim(fields[layout.predictor[m]]);
        const std::optional<std::uint8_t> bits = engine::parse_predictor_names(text_predictor);
        if (!bits) {
          return fail(name, at_line(line_number) + "field " +
                                std::to_string(layout.predictor[m] + 1) +
                                " is not a predictor name: " + detail::quote_field(text_predictor));
        }
        out.predictors.push_back(*bits);
      }
    }
    ++out.rows;
  }
}

Result<Trial> parse_csv_unchecked(std::string_view text, std::string_view name,
                                  const ReadOptions& options) {
  if (text.size() >= 3 && text.substr(0, 3) == "\xEF\xBB\xBF") {
    text.remove_prefix(3);
  }
  detail::LineReader lines(text);
  std::string_view line;
  bool have_line = false;
  std::size_t line_start = 0;
  std::string stated_units;  // from a leading "# units: U" line (encode_csv writes one)
  while (true) {
    line_start = lines.position();
    if (!lines.next(line)) break;
    if (!line.empty() && line.front() == '#') {
      std::string_view comment = detail::trim(line.substr(1));
      constexpr std::string_view key = "units:";
      if (comment.size() >= key.size() && detail::iequals(comment.substr(0, key.size()), key)) {
        stated_units = std::string(detail::trim(comment.substr(key.size())));
      }
      continue;
    }
    if (!detail::is_blank(line)) {
      have_line = true;
      break;
    }
  }
  if (!have_line) {
    return io_error(name, "empty file");
  }
  std::vector<std::string_view> fields;
  detail::split(line, ',', fields);
  const bool has_header = !std::all_of(fields.begin(), fields.end(), looks_numeric);

  Trial trial;
  Layout layout;
  bool first_row_pending = false;  // the line already read is data (no header)
  if (has_header) {
    Result<Layout> parsed = header_layout(fields, trial.labels, name);
    if (!parsed) {
      return parsed.error();
    }
    layout = std::move(parsed.value());
  } else {
    if (fields.size() % 3 != 0) {
      return io_error(name, at_line(lines.line_number()) +
                                "a CSV without header needs 3 columns "
                                "per marker, found " +
                                std::to_string(fields.size()));
    }
    layout.column_count = fields.size();
    for (std::size_t m = 0; m < fields.size() / 3; ++m) {
      trial.labels.push_back(detail::default_marker_label(m));
      layout.xyz.push_back({3 * m, 3 * m + 1, 3 * m + 2});
    }
    first_row_pending = true;
  }
  const std::size_t markers = trial.labels.size();
  const bool with_states = !layout.state.empty();
  const bool with_sd = !layout.sd.empty();
  const bool with_predictors = !layout.predictor.empty();

  // The data rows (from the first line after the header, or the first line without one),
  // parsed in two pieces split at a line break, the second on another thread, when long.
  const std::size_t body_begin = first_row_pending ? line_start : lines.position();
  const std::size_t lines_before_body = lines.line_number() - (first_row_pending ? 1 : 0);
  const std::string_view body = text.substr(body_begin);
  constexpr std::size_t kParallelBytes = std::size_t{1} << 20;
  std::size_t cut = body.size();
  if (body.size() >= kParallelBytes) {
    const std::size_t newline = body.find('\n', body.size() / 2);
    if (newline != std::string_view::npos) cut = newline + 1;
  }
  const std::string_view head = body.substr(0, cut);
  const std::string_view tail = body.substr(cut);
  // Rows are parsed in place into the trial's matrices, sized for the most rows each piece can
  // hold: its lines, and the bytes a row of column_count fields needs (so a file of mostly
  // blank lines cannot make a huge reservation).
  const auto capacity = [&](std::string_view piece, std::size_t line_count) {
    return std::min(line_count, piece.size() / std::max<std::size_t>(1, layout.column_count) + 1);
  };
  const std::size_t head_lines = detail::count_lines(head);
  RowBlock first;
  RowBlock second;
  first.capacity_rows = capacity(head, head_lines);
  second.capacity_rows = tail.empty() ? 0 : capacity(tail, detail::count_lines(tail));
  const auto columns = static_cast<std::ptrdiff_t>(markers);
  const auto reserved = static_cast<std::ptrdiff_t>(first.capacity_rows + second.capacity_rows);
  trial.positions.resize(reserved, 3 * columns);
  if (with_sd) trial.sd.resize(reserved, columns);
  const auto place = [&](RowBlock& block, std::size_t first_row) {
    block.values = trial.positions.data() + first_row * 3 * markers;
    if (with_sd) block.sd_values = trial.sd.data() + first_row * markers;
  };
  place(first, 0);
  place(second, first.capacity_rows);
  const auto parse_piece = [&](std::string_view piece, std::size_t lines_before, RowBlock& out) {
    try {
      parse_rows(piece, lines_before, layout, markers, name, out);
    } catch (const std::bad_alloc&) {
      out.error = io_error(name, "out of memory while reading the CSV data");
    }
  };
  if (!tail.empty()) {
    std::thread worker(parse_piece, tail, lines_before_body + head_lines, std::ref(second));
    parse_piece(head, lines_before_body, first);
    worker.join();
  } else {
    parse_piece(head, lines_before_body, first);
  }
  if (first.error) return *first.error;
  if (second.error) return *second.error;
  const std::size_t rows = first.rows + second.rows;
  const std::int64_t first_frame = first.rows > 0 ? first.first_frame : second.first_frame;
  std::vector<double> times = std::move(first.times);
  times.insert(times.end(), second.times.begin(), second.times.end());
  const auto append = [](auto& into, const auto& from) {
    into.insert(into.end(), from.begin(), from.end());
  };
  std::vector<SampleState> states = std::move(first.states);
  append(states, second.states);
  std::vector<std::uint8_t> predictors = std::move(first.predictors);
  append(predictors, second.predictors);

  // Blank lines leave the reservation larger than the rows: close the hole between the pieces
  // and drop the unused end (a shrink in place).
  if (first.rows < first.capacity_rows && second.rows > 0) {
    std::copy(second.values, second.values + second.rows * 3 * markers,
              trial.positions.data() + first.rows * 3 * markers);
    if (with_sd) {
      std::copy(second.sd_values, second.sd_values + second.rows * markers,
                trial.sd.data() + first.rows * markers);
    }
  }
  const auto frames = static_cast<std::ptrdiff_t>(rows);
  if (frames < reserved) {
    trial.positions.conservativeResize(frames, 3 * columns);
    if (with_sd) trial.sd.conservativeResize(frames, columns);
  }
  if (with_states) {
    trial.states = std::move(states);
  }
  if (with_predictors) {
    trial.predictors = std::move(predictors);
  }
  trial.first_frame = first_frame;
  trial.rate_hz = rate_from_times(times);
  if (trial.rate_hz == 0.0) {
    trial.rate_hz = options.fallback_rate_hz;
  }
  trial.units = stated_units.empty() ? options.fallback_units : stated_units;
  if (!has_header) {
    trial.source_format = "CSV without header (3 columns per marker)";
  } else if (layout.time_column != kNone && trial.rate_hz == 0.0 && rows >= 2) {
    trial.source_format = "CSV with header (time column not uniform)";
  } else {
    trial.source_format = "CSV with header";
  }
  return trial;
}

}  // namespace

Result<Trial> parse_csv(std::string_view text, std::string_view source_name,
                        const ReadOptions& options) {
  try {
    return parse_csv_unchecked(text, source_name, options);
  } catch (const std::bad_alloc&) {
    return io_error(source_name, "out of memory while reading the CSV data");
  } catch (const std::exception& e) {
    return io_error(source_name, std::string("unexpected error: ") + e.what());
  } catch (...) {
    return io_error(source_name, "unexpected error");
  }
}

Result<Trial> read_csv(const std::filesystem::path& path, const ReadOptions& options) {
  Result<detail::FileText> text = detail::map_file_text(path);
  if (!text) {
    return text.error();
  }
  return parse_csv(text.value().view(), path.string(), options);
}

namespace {

// Appends rows [first, last) of `trial` (columns as in the header of encode_csv_unchecked),
// numbered as rows index_offset + f of the whole recording.
void encode_rows(const Trial& trial, std::ptrdiff_t first, std::ptrdiff_t last, std::string& out,
                 std::ptrdiff_t index_offset = 0) {
  const std::ptrdiff_t markers = trial.marker_count();
  const bool with_time = trial.rate_hz > 0.0;
  const bool with_states = !trial.states.empty();
  const bool with_sd = trial.sd.size() != 0;
  const bool with_predictors = !trial.predictors.empty();
  for (std::ptrdiff_t f = first; f < last; ++f) {
    detail::append_integer(out, trial.first_frame + index_offset + f);
    if (with_time) {
      out += ',';
      detail::append_double(out, static_cast<double>(index_offset + f) / trial.rate_hz);
    }
    for (std::ptrdiff_t m = 0; m < markers; ++m) {
      const bool present = engine::marker_observed(trial.positions, f, m);
      for (int axis = 0; axis < 3; ++axis) {
        out += ',';
        detail::append_double(out, present ? trial.positions(f, 3 * m + axis)
                                           : std::numeric_limits<double>::quiet_NaN());
      }
    }
    if (with_states) {
      for (std::ptrdiff_t m = 0; m < markers; ++m) {
        out += ',';
        out += engine::to_string(trial.states[static_cast<std::size_t>(f * markers + m)]);
      }
    }
    if (with_sd) {
      for (std::ptrdiff_t m = 0; m < markers; ++m) {
        out += ',';
        detail::append_double(out, trial.sd(f, m));
      }
    }
    if (with_predictors) {
      for (std::ptrdiff_t m = 0; m < markers; ++m) {
        out += ',';
        out += engine::predictor_names(trial.predictors[static_cast<std::size_t>(f * markers + m)]);
      }
    }
    out += '\n';
  }
}

// The header line (with its line break), or why `trial` cannot be written as CSV.
Result<std::string> csv_header(const Trial& trial, std::string_view name) {
  if (const Expected<void, Error> shape = check_shape(trial); !shape) {
    return io_error(name, "cannot write CSV: " + shape.error().message);
  }
  if (!std::isfinite(trial.rate_hz) || trial.rate_hz < 0.0) {
    return io_error(name, "cannot write CSV: invalid rate");
  }
  for (const std::string& label : trial.labels) {
    if (label.empty() || label.find_first_of(",\"\r\n") != std::string::npos ||
        detail::trim(label) != label) {
      return io_error(name, "cannot write CSV: label " + detail::quote_field(label) +
                                " is empty, padded, or contains a comma, quote or line break");
    }
  }
  if (trial.first_frame > std::numeric_limits<std::int64_t>::max() - trial.positions.rows()) {
    return io_error(name, "cannot write CSV: frame numbers overflow");
  }
  if (trial.units.find_first_of("\r\n") != std::string::npos) {
    return io_error(name, "cannot write CSV: the unit contains a line break");
  }
  // The unit in a leading comment line, which read_csv honours (other readers skip '#' lines).
  std::string out = trial.units.empty() ? std::string() : "# units: " + trial.units + "\n";
  out += trial.rate_hz > 0.0 ? "frame,time" : "frame";
  for (const std::string& label : trial.labels) {
    out += ',' + label + "_x," + label + "_y," + label + "_z";
  }
  if (!trial.states.empty()) {
    for (const std::string& label : trial.labels) out += ',' + label + "_state";
  }
  if (trial.sd.size() != 0) {
    for (const std::string& label : trial.labels) out += ',' + label + "_sd";
  }
  if (!trial.predictors.empty()) {
    for (const std::string& label : trial.labels) out += ',' + label + "_predictor";
  }
  out += '\n';
  return out;
}

// Rows are encoded in chunks of this many, each into a buffer its thread reuses, and written
// in order as they are done: the text never exists whole (a trial-sized buffer is a page fault
// per 4 KiB, a large share of a fill's time on the development VM).
constexpr std::ptrdiff_t kChunkRows = 256;
// From this many frames a second thread encodes every other chunk.
constexpr std::ptrdiff_t kParallelFrames = 2000;

// Encodes the rows of `trial` chunk by chunk and passes the chunks to `sink` in order;
// false when the sink failed. Encoding throws only std::bad_alloc.
bool write_rows(const Trial& trial, const detail::ByteSink& sink) {
  const std::ptrdiff_t frames = trial.positions.rows();
  const std::ptrdiff_t chunks = (frames + kChunkRows - 1) / kChunkRows;
  std::atomic<std::ptrdiff_t> next_chunk{0};
  std::mutex mutex;
  std::condition_variable turn;
  std::ptrdiff_t written = 0;  // chunks passed to the sink (guarded by mutex)
  bool stopped = false;        // the sink failed or a thread threw (guarded by mutex)
  bool sink_failed = false;
  std::exception_ptr failure;
  const auto work = [&]() {
    std::string buffer;
    try {
      for (std::ptrdiff_t c = next_chunk++; c < chunks; c = next_chunk++) {
        buffer.clear();
        encode_rows(trial, c * kChunkRows, std::min(frames, (c + 1) * kChunkRows), buffer);
        std::unique_lock<std::mutex> lock(mutex);
        turn.wait(lock, [&]() { return stopped || written == c; });
        if (stopped) return;
        if (!sink(buffer)) {
          stopped = sink_failed = true;
          turn.notify_all();
          return;
        }
        ++written;
        turn.notify_all();
      }
    } catch (...) {
      const std::lock_guard<std::mutex> lock(mutex);
      if (!failure) failure = std::current_exception();
      stopped = true;
      turn.notify_all();
    }
  };
  if (frames < kParallelFrames) {
    work();
  } else {
    std::thread worker(work);
    work();
    worker.join();
  }
  if (failure) std::rethrow_exception(failure);
  return !sink_failed;
}

}  // namespace

Result<std::string> encode_csv(const Trial& trial, std::string_view source_name) {
  try {
    Result<std::string> text = csv_header(trial, source_name);
    if (!text) return text.error();
    encode_rows(trial, 0, trial.positions.rows(), text.value());
    return text;
  } catch (const std::bad_alloc&) {
    return io_error(source_name, "out of memory while encoding CSV");
  } catch (const std::exception& e) {
    return io_error(source_name, std::string("unexpected error: ") + e.what());
  }
}

Result<std::string> encode_csv_header(const Trial& layout, std::string_view name) {
  try {
    return csv_header(layout, name);
  } catch (const std::bad_alloc&) {
    return io_error(name, "out of memory while encoding CSV");
  }
}

void encode_csv_rows(const Trial& rows, std::ptrdiff_t index_offset, std::string& out) {
  encode_rows(rows, 0, rows.positions.rows(), out, index_offset);
}

Result<void> write_csv(const std::filesystem::path& path, const Trial& trial) {
  const Result<std::string> header = csv_header(trial, path.string());
  if (!header) return header.error();
  std::optional<IoError> encode_error;
  Result<void> written = detail::write_file(path, [&](const detail::ByteSink& sink) {
    try {
      return sink(header.value()) && write_rows(trial, sink);
    } catch (const std::bad_alloc&) {
      encode_error = io_error(path.string(), "out of memory while encoding CSV");
    } catch (const std::exception& e) {
      encode_error = io_error(path.string(), std::string("unexpected error: ") + e.what());
    }
    return false;
  });
  if (encode_error) return *encode_error;
  return written;
}

}  // namespace markerfill::formats
