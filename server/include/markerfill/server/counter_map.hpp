#pragma once

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>

namespace markerfill::server {

// Event counts by reason name (the names are the protocol's and the daemon's own error names).
class CounterMap {
 public:
  void add(const std::string& reason, std::uint64_t n = 1) { counts_[reason] += n; }
  [[nodiscard]] std::uint64_t get(const std::string& reason) const {
    const auto it = counts_.find(reason);
    return it == counts_.end() ? 0 : it->second;
  }
  [[nodiscard]] std::uint64_t total() const {
    std::uint64_t sum = 0;
    for (const auto& [reason, n] : counts_) sum += n;
    return sum;
  }
  [[nodiscard]] nlohmann::json to_json() const {
    nlohmann::json out = nlohmann::json::object();
    for (const auto& [reason, n] : counts_) out[reason] = n;
    return out;
  }

 private:
  std::map<std::string, std::uint64_t> counts_;
};

}  // namespace markerfill::server
