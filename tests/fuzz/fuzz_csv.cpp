// libFuzzer target: the CSV reader on arbitrary text (typed error or a trial, never a crash).
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "markerfill/formats/csv.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  (void)markerfill::formats::parse_csv(std::string_view(reinterpret_cast<const char*>(data), size),
                                       "fuzz.csv");
  return 0;
}
