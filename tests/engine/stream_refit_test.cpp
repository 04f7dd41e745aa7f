#include "markerfill/engine/stream_refit.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <memory>
#include <thread>

namespace markerfill::engine {
namespace {

SharedFrame frame(double value) {
  return std::make_shared<const Vector>(Vector::Constant(3, value));
}

TEST(FrameInbox, AFrameAlreadyThereIsReturnedWithoutWaitingForTheBatch) {
  FrameInbox inbox;
  for (int i = 0; i < 3; ++i) inbox.put(frame(i));
  const SharedFrame f = inbox.wait_for(1, 100);  // frame 100 never comes; must not block
  ASSERT_NE(f, nullptr);
  EXPECT_EQ((*f)(0), 1.0);
}

// The waiter is woken by the frame it asked to wake at, not by the ones before it, and gets
// the frame it asked for.
TEST(FrameInbox, AWaiterWakesOnceItsWakeFrameHasCome) {
  for (std::size_t batch = 1; batch <= 4; ++batch) {
    FrameInbox inbox;
    inbox.put(frame(0));
    std::atomic<bool> returned{false};
    SharedFrame got;
    std::thread waiter([&] {
      got = inbox.wait_for(1, batch);
      returned = true;
    });
    while (!inbox.has_waiter()) std::this_thread::yield();
    for (std::size_t i = 1; i < batch; ++i) inbox.put(frame(static_cast<double>(i)));
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    EXPECT_FALSE(returned.load()) << "batch " << batch;  // frames 1..batch-1 are in, not batch
    inbox.put(frame(static_cast<double>(batch)));
    waiter.join();
    ASSERT_NE(got, nullptr);
    EXPECT_EQ((*got)(0), 1.0);
  }
}

TEST(FrameInbox, ClosingReleasesAWaiterWithTheFrameIfItCame) {
  FrameInbox inbox;
  SharedFrame first = frame(-1);
  SharedFrame second = frame(-1);
  std::thread waiter([&] {
    first = inbox.wait_for(0, 5);   // frame 0 comes, frame 5 never does
    second = inbox.wait_for(2, 5);  // never comes
  });
  while (!inbox.has_waiter()) std::this_thread::yield();
  inbox.put(frame(7));
  while (!inbox.has_waiter()) std::this_thread::yield();  // now waiting for frame 2
  inbox.close();
  waiter.join();
  ASSERT_NE(first, nullptr);
  EXPECT_EQ((*first)(0), 7.0);
  EXPECT_EQ(second, nullptr);
  // After close, put still appends and from() sees it.
  inbox.put(frame(8));
  EXPECT_EQ(inbox.from(0).size(), 2U);
}

}  // namespace
}  // namespace markerfill::engine
