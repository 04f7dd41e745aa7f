#pragma once

#include <cstdint>
#include <map>
#include <string>

namespace markerfill::server {

// Rate limit for repetitive warnings: per key, at most one line per interval.
class LogLimiter {
 public:
  explicit LogLimiter(std::int64_t interval_ns = 1'000'000'000) : interval_ns_(interval_ns) {}

  // True when a line for `key` may be written now; `suppressed` receives how many were
  // swallowed since the last one.
  bool allow(const std::string& key, std::int64_t now_ns, std::uint64_t& suppressed);

 private:
  struct Entry {
    std::int64_t last_ns = 0;
    std::uint64_t suppressed = 0;
    bool logged = false;
  };
  std::int64_t interval_ns_;
  std::map<std::string, Entry> entries_;
};

}  // namespace markerfill::server
