#pragma once

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace markerfill::engine {

// Runs independent tasks and returns when every one has finished. The engine starts no thread
// of its own: a caller that wants the tasks run in parallel passes a runner that uses its
// threads (run_on_threads below is the CLI's and the Python binding's).
//
// A task may throw (std::bad_alloc on a trial too large for the machine). A runner must then
// still wait for every task it started and rethrow one of the exceptions on the calling thread
// once none is running: never let an exception leave a thread, or destroy a joinable
// std::thread (both call std::terminate).
using TaskRunner = std::function<void(const std::vector<std::function<void()>>& tasks)>;

// With an empty runner, the tasks run one after the other on the calling thread.
inline void run_tasks(const TaskRunner& runner, const std::vector<std::function<void()>>& tasks) {
  if (runner) {
    runner(tasks);
    return;
  }
  for (const std::function<void()>& task : tasks) task();
}

// A TaskRunner body: every task on a std::thread of its own, the first on the caller's. Every
// thread is joined before it returns; then the first exception any task threw is rethrown. A
// thread that cannot be started (std::system_error, std::bad_alloc: no memory for its stack)
// runs its task on the calling thread instead.
inline void run_on_threads(const std::vector<std::function<void()>>& tasks) {
  if (tasks.empty()) return;
  std::mutex mutex;
  std::exception_ptr first_error;
  const auto guarded = [&](const std::function<void()>& task) noexcept {
    try {
      task();
    } catch (...) {
      const std::lock_guard<std::mutex> lock(mutex);
      if (!first_error) first_error = std::current_exception();
    }
  };
  std::vector<std::thread> threads;
  std::vector<std::size_t> on_caller;  // tasks whose thread did not start
  try {
    threads.reserve(tasks.size() - 1);
    on_caller.reserve(tasks.size() - 1);
  } catch (...) {
    // Both vectors stay usable; a push that fails below runs the task here at once.
  }
  for (std::size_t i = 1; i < tasks.size(); ++i) {
    try {
      threads.emplace_back(guarded, std::cref(tasks[i]));
    } catch (...) {
      try {
        on_caller.push_back(i);
      } catch (...) {
        guarded(tasks[i]);
      }
    }
  }
  guarded(tasks.front());
  for (std::size_t i : on_caller) guarded(tasks[i]);
  for (std::thread& thread : threads) thread.join();
  if (first_error) std::rethrow_exception(first_error);
}

// body(i) for every i in [0, count), through one runner task per hardware thread, each taking
// the next unclaimed index: items of uneven cost still keep every core busy. `body` must be
// safe to call concurrently for different indices. When a body throws, no worker claims a new
// index, and the runner rethrows the exception once the items in progress are done.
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
    for (std::size_t i = next++; i < count; i = next++) {
      try {
        body(i);
      } catch (...) {
        next = count;  // the other workers stop at their next claim
        throw;
      }
    }
  };
  runner(std::vector<std::function<void()>>(workers, worker));
}

}  // namespace markerfill::engine
