// libFuzzer target: the C3D reader on arbitrary bytes (typed error or a trial, never a crash).
#include <cstddef>
#include <cstdint>
#include <span>

#include "markerfill/formats/c3d_reader.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  (void)markerfill::formats::parse_c3d(std::span<const std::uint8_t>(data, size), "fuzz.c3d");
  return 0;
}
