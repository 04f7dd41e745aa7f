#pragma once

#include <string>

namespace markerfill::formats {

// Values a reader uses only where the file itself says nothing. They never override what a
// file states (units are never converted or relabelled).
struct ReadOptions {
  std::string fallback_units;     // used when the file names no length unit (CSV always)
  double fallback_rate_hz = 0.0;  // used when the file gives no sample rate (or 0)
};

}  // namespace markerfill::formats
