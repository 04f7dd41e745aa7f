#pragma once

#include <cstddef>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

namespace markerfill::bridges::testing {

inline std::filesystem::path bundled_natnet(const std::string& name) {
  return std::filesystem::path(MARKERFILL_TEST_DATA_DIR) / "natnet" / name;
}

inline std::filesystem::path shared_natnet(const std::string& name) {
  return std::filesystem::path(MARKERFILL_SHARED_DATA_DIR) / "natnet" / name;
}

inline std::vector<std::byte> read_bytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  const std::vector<char> chars((std::istreambuf_iterator<char>(in)),
                                std::istreambuf_iterator<char>());
  std::vector<std::byte> bytes(chars.size());
  for (std::size_t i = 0; i < chars.size(); ++i) bytes[i] = static_cast<std::byte>(chars[i]);
  return bytes;
}

}  // namespace markerfill::bridges::testing
