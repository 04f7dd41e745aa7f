#pragma once

#include <chrono>
#include <cstdint>
#include <string>

namespace markerfill::clients {

// A progress line on stderr, redrawn at most every 200 ms, only when stderr is a terminal.
class Progress {
 public:
  Progress(std::string label, std::int64_t total);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  void update(std::int64_t done);
  // The same when the total is known only once the work has started.
  void update(std::int64_t done, std::int64_t total);
  void finish();

 private:
  std::string label_;
  std::int64_t total_;
  bool enabled_;
  bool drawn_ = false;
  std::chrono::steady_clock::time_point last_;
};

}  // namespace markerfill::clients
