#pragma once

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <functional>
#include <thread>
#include <vector>

namespace markerfill::engine {

// Runs independent tasks and returns when every one has finished. The engine starts no thread
// of its own: a caller that wants the tasks run in parallel passes a runner that uses its
// threads (the CLI's runs them on one std::thread each). Tasks do not throw.
using TaskRunner = std::function<void(const std::vector<std::function<void()>>& tasks)>;

// With an empty runner, the tasks run one after the other on the calling thread.
inline void run_tasks(const TaskRunner& runner, const std::vector<std::function<void()>>& tasks) {
  if (runner) {
    runner(tasks);
    return;
  }
  for (const std::function<void()>& task : tasks) task();
}

// body(i) for every i in [0, count), through one runner task per hardware thread, each taking
// the next unclaimed index: items of uneven cost still keep every core busy. `body` must be
// safe to call concurrently for different indices.
inline void run_indexed(const TaskRunner& runner, std::size_t count,
                        const std::function<void(std::size_t)>& body) {
  const std::size_t workers =
      runner ? std::min<std::size_t>(count, std::max(1U, std::thread::hardware_concurrency())) : 1;
  if (workers <= 1) {
    for (std::size_t i = 0; i < count; ++i) body(i);
    return;
  }
  std::atomic<std::size_t> next{0};
  const std::function<void()> worker = [&]() {
    for (std::size_t i = next++; i < count; i = next++) body(i);
  };
  runner(std::vector<std::function<void()>>(workers, worker));
}

}  // namespace markerfill::engine
