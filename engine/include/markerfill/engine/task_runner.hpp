#pragma once

#include <functional>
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

}  // namespace markerfill::engine
