#include "markerfill/engine/task_runner.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <new>
#include <stdexcept>
#include <thread>
#include <vector>

namespace markerfill::engine {
namespace {

TaskRunner thread_runner() {
  return run_on_threads;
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

// A task that runs out of memory while the others are still running: every thread is joined
// (their tasks ran to the end) and the std::bad_alloc reaches the caller, no std::terminate.
// The throwing task is the caller's own and, in the second case, another thread's.
TEST(TaskRunner, BadAllocInATaskJoinsEveryThreadAndRethrowsOnTheCaller) {
  for (std::size_t thrower : {0U, 2U}) {
    std::vector<std::atomic<int>> finished(4);
    std::vector<std::function<void()>> tasks;
    for (std::size_t i = 0; i < finished.size(); ++i) {
      tasks.emplace_back([&finished, i, thrower]() {
        if (i == thrower) throw std::bad_alloc();
        std::this_thread::sleep_for(std::chrono::milliseconds(40));
        finished[i] = 1;
      });
    }
    EXPECT_THROW(run_tasks(thread_runner(), tasks), std::bad_alloc) << "thrower " << thrower;
    for (std::size_t i = 0; i < finished.size(); ++i) {
      if (i != thrower) {
        EXPECT_EQ(finished[i].load(), 1) << "task " << i << " not waited for";
      }
    }
  }
}

// Several tasks throw: one exception reaches the caller (the first thrown), after all joined.
TEST(TaskRunner, SeveralThrowingTasksRethrowOneException) {
  std::atomic<int> slow_done{0};
  const std::vector<std::function<void()>> tasks = {
      []() { throw std::runtime_error("first"); },
      [&]() {
        std::this_thread::sleep_for(std::chrono::milliseconds(30));
        slow_done = 1;
        throw std::bad_alloc();
      },
  };
  EXPECT_THROW(run_on_threads(tasks), std::runtime_error);
  EXPECT_EQ(slow_done.load(), 1);
}

// run_indexed: a body that throws stops further claims, the items in progress finish, and the
// exception reaches the caller; without a runner it propagates from the serial loop.
TEST(TaskRunner, RunIndexedRethrowsABodysBadAllocAfterTheItemsInProgress) {
  for (const TaskRunner& runner : {TaskRunner{}, thread_runner()}) {
    std::atomic<int> in_progress{0};
    std::atomic<int> started{0};
    EXPECT_THROW(run_indexed(runner, 10000,
                             [&](std::size_t i) {
                               ++in_progress;
                               ++started;
                               if (i == 3) {
                                 --in_progress;
                                 throw std::bad_alloc();
                               }
                               std::this_thread::sleep_for(std::chrono::microseconds(200));
                               --in_progress;
                             }),
                 std::bad_alloc);
    EXPECT_EQ(in_progress.load(), 0);
    EXPECT_LT(started.load(), 10000);
  }
}

}  // namespace
}  // namespace markerfill::engine
