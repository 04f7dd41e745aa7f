#include "markerfill/engine/task_runner.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>
#include <vector>

namespace markerfill::engine {
namespace {

TaskRunner thread_runner() {
  return [](const std::vector<std::function<void()>>& tasks) {
    std::vector<std::thread> threads;
    for (std::size_t i = 1; i < tasks.size(); ++i) threads.emplace_back(tasks[i]);
    if (!tasks.empty()) tasks.front()();
    for (std::thread& t : threads) t.join();
  };
}

// Law: run_indexed calls the body exactly once per index, with or without threads, for any
// count (including none and fewer items than threads).
TEST(TaskRunner, RunIndexedCallsEveryIndexOnce) {
  for (const TaskRunner& runner : {TaskRunner{}, thread_runner()}) {
    for (std::size_t count : {0U, 1U, 2U, 3U, 7U, 64U, 1000U}) {
      std::vector<std::atomic<int>> calls(count);
      run_indexed(runner, count, [&](std::size_t i) { calls[i].fetch_add(1); });
      for (std::size_t i = 0; i < count; ++i) {
        ASSERT_EQ(calls[i].load(), 1) << "index " << i << " of " << count;
      }
    }
  }
}

// Items of very uneven cost still all finish, and the caller returns only after the last.
TEST(TaskRunner, RunIndexedReturnsAfterTheLastItem) {
  std::atomic<int> done{0};
  run_indexed(thread_runner(), 5, [&](std::size_t i) {
    if (i == 0) std::this_thread::sleep_for(std::chrono::milliseconds(30));
    done.fetch_add(1);
  });
  EXPECT_EQ(done.load(), 5);
}

}  // namespace
}  // namespace markerfill::engine
