#include "markerfill/server/log_limiter.hpp"

namespace markerfill::server {

bool LogLimiter::allow(const std::string& key, std::int64_t now_ns, std::uint64_t& suppressed) {
  Entry& entry = entries_[key];
  if (entry.logged && now_ns - entry.last_ns < interval_ns_) {
    ++entry.suppressed;
    return false;
  }
  suppressed = entry.suppressed;
  entry = Entry{now_ns, 0, true};
  return true;
}

}  // namespace markerfill::server
