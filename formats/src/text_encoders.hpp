#pragma once

// The TRC and QTM TSV writers in pieces, for a file written as its frames arrive. Internal to
// markerfill_formats.

#include <cstdint>
#include <string>
#include <string_view>

#include "markerfill/formats/result.hpp"
#include "markerfill/formats/trial.hpp"

namespace markerfill::formats::detail {

// The five TRC header lines and the blank line of encode_trc for `layout` with `frames` frames;
// NumFrames (and OrigNumFrames unless the trial's origin states it) zero-padded to
// `count_width` digits, so that the count can be rewritten in place.
Result<std::string> encode_trc_header(const Trial& layout, std::string_view file_name,
                                      std::string_view source, std::int64_t frames,
                                      int count_width);
// The rows of `rows`, its row f being row index_offset + f of the whole file.
void append_trc_rows(const Trial& rows, std::int64_t index_offset, std::string& out);

// The same for QTM TSV (NO_OF_FRAMES zero-padded to `count_width` digits).
Result<std::string> encode_qtm_tsv_header(const Trial& layout, std::string_view source_name,
                                          std::int64_t frames, int count_width);
void append_qtm_tsv_rows(const Trial& rows, std::int64_t index_offset, std::string& out);

}  // namespace markerfill::formats::detail
