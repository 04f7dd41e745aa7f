// libFuzzer target: the TRC reader on arbitrary text (typed error or a trial, never a crash).
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "markerfill/formats/trc.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  (void)markerfill::formats::parse_trc(std::string_view(reinterpret_cast<const char*>(data), size),
                                       "fuzz.trc");
  return 0;
}
