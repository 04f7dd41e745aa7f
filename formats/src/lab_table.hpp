#pragma once
// Shared by the readers of lab exports (Nexus CSV, QTM TSV, Motive CSV): the data rows of a
// delimited table, marker columns given. Internal to markerfill_formats.
#include <array>
#include <cstddef>
#include <cstdint>
#include <exception>
#include <new>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "markerfill/formats/result.hpp"
#include "markerfill/formats/trial.hpp"

namespace markerfill::formats::detail {

inline constexpr std::size_t kNoColumn = static_cast<std::size_t>(-1);

struct TableLayout {
  char separator = ',';
  std::size_t frame_column = kNoColumn;         // integer frame numbers, or none
  std::size_t time_column = kNoColumn;          // seconds, or none
  std::vector<std::array<std::size_t, 3>> xyz;  // per marker
  bool zero_is_missing = false;  // a sample with all three coordinates exactly 0 is missing
  bool null_is_missing = false;  // "NULL" (any case) is a missing coordinate
};

struct TableRows {
  std::vector<double> values;  // rows × 3·markers
  std::vector<double> times;   // one per row with a time column
  std::optional<std::int64_t> first_frame;
  std::size_t rows = 0;
  std::size_t end_offset = 0;  // where in the text the table stopped
};

// Parses rows from `offset` until the end of the text or, when `stop_at_blank`, the first line
// whose fields are all blank. Rows shorter than a needed column are errors; extra columns are
// ignored.
Result<TableRows> parse_table(std::string_view text, std::size_t offset, std::size_t lines_before,
                              const TableLayout& layout, bool stop_at_blank, std::string_view name);

// Moves parsed rows into `trial.positions` (labels already set).
void store_rows(TableRows&& rows, Trial& trial);

// Runs a reader on untrusted text: an allocation failure or any other exception becomes one
// IoError naming `what` ("the Nexus CSV"), never an exception out of the reader.
template <typename Parse>
Result<Trial> parse_guarded(std::string_view source_name, std::string_view what, Parse&& parse) {
  try {
    return parse();
  } catch (const std::bad_alloc&) {
    return io_error(source_name, "out of memory while reading " + std::string(what));
  } catch (const std::exception& e) {
    return io_error(source_name, std::string("unexpected error: ") + e.what());
  }
}

// Uniform rate of a time column (0 when not uniform or fewer than two rows).
double uniform_rate(const std::vector<double>& times);

}  // namespace markerfill::formats::detail
