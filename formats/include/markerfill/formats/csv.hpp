#pragma once

#include <filesystem>
#include <string>
#include <string_view>

#include "markerfill/formats/read_options.hpp"
#include "markerfill/formats/result.hpp"
#include "markerfill/formats/trial.hpp"

namespace markerfill::formats {

// Comma separated marker data, in one of two layouts:
//  - with a header row: optional leading `frame` and `time` columns, then per marker the
//    columns `<label>_x,<label>_y,<label>_z`, optionally followed by `<label>_state` (a name
//    from engine::to_string), `<label>_sd` and `<label>_predictor` (engine::predictor_names:
//    e.g. "subspace+relational", empty for none) columns, which are read into Trial::states,
//    Trial::sd and Trial::predictors;
//  - without a header (the MoGapFill layout): 3·N numeric columns, markers named M1..MN.
// Lines starting with '#' before the header are comments; a comment "# units: U" states the
// length unit (as encode_csv writes it), else ReadOptions::fallback_units applies. A coordinate
// that is empty or NaN (any case) makes the sample missing. The rate is taken from a uniform `time`
// column when there is one, else ReadOptions::fallback_rate_hz (0 = unknown). Trial::first_frame is
// the first `frame` value (1 without a frame column). Rows with a different number of fields or
// non-numeric fields are errors.
Result<Trial> read_csv(const std::filesystem::path& path, const ReadOptions& options = {});
Result<Trial> parse_csv(std::string_view text, std::string_view source_name,
                        const ReadOptions& options = {});

// Writes the header layout, after a "# units: U" comment line when the trial names its unit:
// `frame`, `time` (only when rate_hz > 0, as i / rate_hz), the
// coordinate columns, then `_state`, `_sd` and `_predictor` columns when the trial has states /
// sd / predictors. Missing
// values are written as NaN; numbers use the shortest text that reads back exactly. Labels
// must be non-empty and free of commas, quotes, line breaks and edge white space.
Result<void> write_csv(const std::filesystem::path& path, const Trial& trial);
Result<std::string> encode_csv(const Trial& trial, std::string_view source_name);

// encode_csv in pieces, for a file written as its frames arrive: the header of `layout` (its
// columns follow from the labels, rate, units and which of states / sd / predictors it has),
// then the rows of trials with the same columns, each numbered from `index_offset` (its row f
// is row index_offset + f of the whole: frame first_frame + index_offset + f, time from it).
// The concatenation equals encode_csv of the whole trial. Rows throw only std::bad_alloc.
Result<std::string> encode_csv_header(const Trial& layout, std::string_view name);
void encode_csv_rows(const Trial& rows, std::ptrdiff_t index_offset, std::string& out);

}  // namespace markerfill::formats
