#include "fill_limits.hpp"

#include <cstdio>

namespace markerfill::clients {

double estimate_fill_bytes(std::int64_t frames, std::int64_t markers) {
  const double d = 3.0 * static_cast<double>(markers);
  return 8.0 * (4.0 * d * d + 10.0 * static_cast<double>(frames) * d);
}

Expected<void, Error> check_fill_size(std::int64_t frames, std::int64_t markers,
                                      double max_memory_gib) {
  if (max_memory_gib <= 0.0) return {};
  const double gib = estimate_fill_bytes(frames, markers) / (1024.0 * 1024.0 * 1024.0);
  if (gib <= max_memory_gib) return {};
  char line[256];
  std::snprintf(line, sizeof line,
                "%lld frames x %lld markers needs about %.1f GiB, above the %.1f GiB cap "
                "(raise it with --max-memory-gib, 0 = no cap)",
                static_cast<long long>(frames), static_cast<long long>(markers), gib,
                max_memory_gib);
  return Error{std::string(line)};
}

}  // namespace markerfill::clients
