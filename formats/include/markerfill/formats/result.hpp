#pragma once

#include <string>
#include <string_view>

#include "markerfill/common/expected.hpp"

namespace markerfill::formats {

// Why a read or write failed. `message` is one line: "<file>: <problem>".
struct IoError {
  std::string message;

  friend bool operator==(const IoError&, const IoError&) = default;
};

// Builds an IoError "<source>: <problem>"; line breaks in either part become spaces so the
// message stays on one line.
IoError io_error(std::string_view source, std::string_view problem);

// What readers and writers return instead of throwing: markerfill::Expected with IoError
// (Result<void> for writers).
template <class T>
using Result = Expected<T, IoError>;

}  // namespace markerfill::formats
