// Progress on a real pseudo-terminal as stderr: drawn by its thread once the work has run
// show_after, erased on finish and before a line of its own; nothing for quick work.
#include "progress.hpp"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>

namespace markerfill::clients {
namespace {

// stderr on the child side of a new pseudo-terminal while it lives; read() drains the rest.
class StderrOnPty {
 public:
  StderrOnPty() {
    master_ = posix_openpt(O_RDWR | O_NOCTTY);
    if (master_ < 0 || grantpt(master_) != 0 || unlockpt(master_) != 0) return;
    const char* name = ptsname(master_);
    if (name == nullptr) return;
    slave_ = open(name, O_RDWR | O_NOCTTY);
    if (slave_ < 0) return;
    std::fflush(stderr);
    saved_ = dup(STDERR_FILENO);
    ok_ = saved_ >= 0 && dup2(slave_, STDERR_FILENO) >= 0;
    fcntl(master_, F_SETFL, fcntl(master_, F_GETFL) | O_NONBLOCK);
  }
  ~StderrOnPty() {
    restore();
    if (slave_ >= 0) close(slave_);
    if (master_ >= 0) close(master_);
  }
  StderrOnPty(const StderrOnPty&) = delete;
  StderrOnPty& operator=(const StderrOnPty&) = delete;

  [[nodiscard]] bool ok() const { return ok_; }
  void restore() {
    if (saved_ < 0) return;
    std::fflush(stderr);
    dup2(saved_, STDERR_FILENO);
    close(saved_);
    saved_ = -1;
  }
  std::string read_all() {
    std::string out;
    char buffer[4096];
    for (ssize_t n; (n = read(master_, buffer, sizeof buffer)) > 0;) {
      out.append(buffer, static_cast<std::size_t>(n));
    }
    return out;
  }

 private:
  int master_ = -1;
  int slave_ = -1;
  int saved_ = -1;
  bool ok_ = false;
};

using namespace std::chrono_literals;

TEST(Progress, DrawnOnATerminalAfterTheDelayAndErasedAtTheEnd) {
  StderrOnPty pty;
  ASSERT_TRUE(pty.ok());
  {
    Progress progress("work", 1000, "frames");
    EXPECT_TRUE(progress.enabled());
    // Reports from two threads, as the fill's callback may come from a worker.
    std::thread other([&] {
      for (int i = 0; i < 400; ++i) {
        progress.update(i);
        std::this_thread::sleep_for(1ms);
      }
    });
    for (int i = 400; i < 800; ++i) {
      progress.update(i);
      std::this_thread::sleep_for(1ms);
    }
    other.join();
    std::this_thread::sleep_until(std::chrono::steady_clock::now() + Progress::show_after + 400ms);
    progress.finish();
  }
  pty.restore();
  const std::string out = pty.read_all();
  EXPECT_NE(out.find("\r\x1b[Kwork ["), std::string::npos) << out;
  EXPECT_NE(out.find("/1000 frames), "), std::string::npos) << out;
  ASSERT_GE(out.size(), 4u);
  EXPECT_EQ(out.substr(out.size() - 4), "\r\x1b[K") << "the line is not erased at the end";
}

TEST(Progress, StageAndCountWithoutTotal) {
  StderrOnPty pty;
  ASSERT_TRUE(pty.ok());
  {
    Progress progress("fill", 0, "frames");
    progress.stage("filling 10 frames");
    std::this_thread::sleep_until(std::chrono::steady_clock::now() + Progress::show_after + 300ms);
    progress.update(42);
    std::this_thread::sleep_for(500ms);
    progress.print_line("fill: a notice");
    std::this_thread::sleep_for(500ms);
  }
  pty.restore();
  const std::string out = pty.read_all();
  EXPECT_NE(out.find("\r\x1b[Kfill: filling 10 frames, "), std::string::npos) << out;
  EXPECT_NE(out.find("\r\x1b[Kfill: 42 frames, "), std::string::npos) << out;
  // The notice starts on a clean line (the pty turns \n into \r\n).
  EXPECT_NE(out.find("\r\x1b[Kfill: a notice\r\n"), std::string::npos) << out;
  // And the progress comes back after it.
  EXPECT_NE(out.find("fill: 42 frames, ", out.find("fill: a notice")), std::string::npos) << out;
}

TEST(Progress, QuickWorkPrintsNothing) {
  StderrOnPty pty;
  ASSERT_TRUE(pty.ok());
  {
    Progress progress("quick", 10);
    for (int i = 0; i <= 10; ++i) progress.update(i);
  }
  pty.restore();
  EXPECT_EQ(pty.read_all(), "");
}

TEST(Progress, NotATerminalNeverDraws) {
  // stderr of the test runner is a pipe or a file under ctest; a pipe for certain here.
  int fds[2];
  ASSERT_EQ(pipe(fds), 0);
  std::fflush(stderr);
  const int saved = dup(STDERR_FILENO);
  ASSERT_GE(dup2(fds[1], STDERR_FILENO), 0);
  {
    Progress progress("piped", 100);
    EXPECT_FALSE(progress.enabled());
    progress.update(50);
    progress.stage("working");
    std::this_thread::sleep_until(std::chrono::steady_clock::now() + Progress::show_after + 300ms);
  }
  std::fflush(stderr);
  dup2(saved, STDERR_FILENO);
  close(saved);
  close(fds[1]);
  char buffer[256];
  EXPECT_EQ(read(fds[0], buffer, sizeof buffer), 0);
  close(fds[0]);
}

}  // namespace
}  // namespace markerfill::clients
