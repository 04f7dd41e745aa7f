#pragma once

#include <Eigen/Core>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "markerfill/engine/streaming_filler.hpp"

namespace markerfill::server {

// Builds stream fillers off the daemon's socket thread: a new stream's filler allocates and
// initialises O(D²) state (D = 3 × markers), which at hundreds of markers would hold every
// other stream's frames while it runs. One worker thread at a lower scheduling priority takes
// jobs in order; the socket thread collects the results (the worker signals an eventfd that it
// polls). Retired fillers are destroyed on the worker too (their destructor waits for a refit
// still running).
class StreamBuilder {
 public:
  struct Job {
    std::uint64_t id = 0;
    std::string stream;
    Eigen::Index coordinates = 0;
    engine::StreamingOptions options;
    engine::RefitLauncher launcher;
  };
  struct Built {
    std::uint64_t id = 0;
    std::string stream;
    std::unique_ptr<engine::StreamingFiller> filler;  // null when the build failed
    std::string error;                                // why it failed
    std::int64_t build_ns = 0;                        // steady time the build took
  };

  StreamBuilder();
  // Joins the worker; jobs not started are dropped, results not taken are destroyed.
  ~StreamBuilder();
  StreamBuilder(const StreamBuilder&) = delete;
  StreamBuilder& operator=(const StreamBuilder&) = delete;

  void submit(Job job);
  void retire(std::unique_ptr<engine::StreamingFiller> filler);
  // Every finished build, oldest first (clears the eventfd).
  [[nodiscard]] std::vector<Built> take_done();
  // Readable (POLLIN) while finished builds wait in take_done(); -1 when eventfd failed
  // (then the daemon finds results at its next poll timeout).
  [[nodiscard]] int event_fd() const { return event_fd_; }
  // Jobs submitted and not yet taken back.
  [[nodiscard]] std::size_t outstanding() const;

 private:
  void work();

  int event_fd_ = -1;
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::deque<Job> jobs_;
  std::vector<std::unique_ptr<engine::StreamingFiller>> retired_;
  std::vector<Built> done_;
  std::size_t outstanding_ = 0;
  bool stop_ = false;
  std::thread worker_;  // last: started once everything above exists
};

}  // namespace markerfill::server
