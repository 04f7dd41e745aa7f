// The real markerfilld binary as a subprocess: SIGTERM mid-stream, and bad configurations.
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>

#include "test_support.hpp"

namespace markerfill::server::test {
namespace {

using namespace std::chrono_literals;
using SteadyClock = std::chrono::steady_clock;

struct Child {
  pid_t pid = -1;
  int out_fd = -1;
  int err_fd = -1;
};

Child spawn(const std::vector<std::string>& args) {
  int out_pipe[2];
  int err_pipe[2];
  if (pipe(out_pipe) != 0 || pipe(err_pipe) != 0) return {};
  std::vector<char*> argv;
  std::vector<std::string> storage = args;
  storage.insert(storage.begin(), MARKERFILLD_PATH);
  for (std::string& a : storage) argv.push_back(a.data());
  argv.push_back(nullptr);
  const pid_t pid = fork();
  if (pid == 0) {
    dup2(out_pipe[1], STDOUT_FILENO);
    dup2(err_pipe[1], STDERR_FILENO);
    close(out_pipe[0]);
    close(err_pipe[0]);
    close(out_pipe[1]);
    close(err_pipe[1]);
    execv(argv[0], argv.data());
    _exit(127);
  }
  close(out_pipe[1]);
  close(err_pipe[1]);
  return Child{pid, out_pipe[0], err_pipe[0]};
}

// One line (without '\n') within the timeout, or what arrived until then.
std::string read_line(int fd, std::chrono::milliseconds timeout) {
  std::string line;
  const auto deadline = SteadyClock::now() + timeout;
  while (SteadyClock::now() < deadline) {
    pollfd p{fd, POLLIN, 0};
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - SteadyClock::now());
    if (poll(&p, 1, static_cast<int>(std::max<std::int64_t>(left.count(), 1))) <= 0) break;
    char c = 0;
    if (read(fd, &c, 1) != 1) break;
    if (c == '\n') break;
    line.push_back(c);
  }
  return line;
}

// Everything until end of file (the child exited), bounded by the timeout.
std::string read_all(int fd, std::chrono::milliseconds timeout) {
  std::string text;
  const auto deadline = SteadyClock::now() + timeout;
  char buffer[4096];
  while (SteadyClock::now() < deadline) {
    pollfd p{fd, POLLIN, 0};
    if (poll(&p, 1, 50) <= 0) continue;
    const ssize_t n = read(fd, buffer, sizeof buffer);
    if (n <= 0) break;
    text.append(buffer, static_cast<std::size_t>(n));
  }
  return text;
}

// Exit status, or -1 (after SIGKILL) when the child did not exit in time.
int wait_exit(pid_t pid, std::chrono::milliseconds timeout, std::chrono::milliseconds* took) {
  const auto start = SteadyClock::now();
  while (SteadyClock::now() - start < timeout) {
    int status = 0;
    if (waitpid(pid, &status, WNOHANG) == pid) {
      if (took) *took = std::chrono::duration_cast<std::chrono::milliseconds>(SteadyClock::now() - start);
      return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    }
    std::this_thread::sleep_for(2ms);
  }
  kill(pid, SIGKILL);
  waitpid(pid, nullptr, 0);
  return -1;
}

struct RunResult {
  int exit_code = -1;
  std::string out;
  std::string err;
};

RunResult run(const std::vector<std::string>& args) {
  Child child = spawn(args);
  RunResult result;
  if (child.pid < 0) return result;
  result.out = read_all(child.out_fd, 5000ms);
  result.err = read_all(child.err_fd, 5000ms);
  result.exit_code = wait_exit(child.pid, 5000ms, nullptr);
  close(child.out_fd);
  close(child.err_fd);
  return result;
}

std::string write_temp(const std::string& name, const std::string& text) {
  const std::filesystem::path path =
      std::filesystem::temp_directory_path() /
      ("markerfilld_test_" + std::to_string(getpid()) + "_" + name);
  std::ofstream(path) << text;
  return path.string();
}

TEST(DaemonProcess, SigtermMidStreamPublishesEverySmoothedFrameAndExitsZeroWithinOneSecond) {
  const std::optional<Recording> recording = load_recording("ktk_derrick_tennis-serve-nan.c3d", 300);
  ASSERT_TRUE(recording);
  Child child = spawn({"--input", "tcp://127.0.0.1:*", "--output", "tcp://127.0.0.1:*",
                       "--output-hwm", "0", "--status-interval-ms", "60000"});
  ASSERT_GT(child.pid, 0);
  const std::string first = read_line(child.err_fd, 10s);
  // "... listening input=<endpoint> output=<endpoint> session=..." (no std::regex: GCC 12
  // -Wmaybe-uninitialized false positive inside <regex> under the sanitizers).
  auto field = [&first](const std::string& key) {
    const std::size_t at = first.find(key);
    if (at == std::string::npos) return std::string();
    const std::size_t start = at + key.size();
    return first.substr(start, first.find(' ', start) - start);
  };
  const std::string input = field("listening input=");
  const std::string output = field(" output=");
  if (input.empty() || output.empty()) {
    wait_exit(child.pid, 10ms, nullptr);
    FAIL() << "first log line: " << first;
  }

  zmq::context_t context;
  Subscriber subscriber(context, output, {"term/"});
  ASSERT_TRUE(subscriber.wait_until_connected(5s));
  Producer producer(context, input);
  producer.send_metadata("term", *recording);
  const auto T = static_cast<std::uint64_t>(recording->frames_mm.rows());
  for (std::uint64_t t = 0; t < T; ++t) {
    producer.send_frame("term", *recording, static_cast<std::ptrdiff_t>(t), t);
  }
  std::vector<std::uint64_t> smoothed;
  std::uint64_t live = 0;
  while (live < T) {
    std::optional<Received> r = subscriber.receive(5s);
    if (!r) break;
    if (const auto* f = std::get_if<protocol::FrameMessage>(&r->message)) {
      if (f->smoothed) {
        smoothed.push_back(f->sequence);
      } else {
        ++live;
      }
    }
  }
  ASSERT_EQ(live, T);
  ASSERT_LT(smoothed.size(), T) << "the fixed lag holds frames back until the signal";

  ASSERT_EQ(kill(child.pid, SIGTERM), 0);
  std::chrono::milliseconds took{0};
  const int code = wait_exit(child.pid, 3000ms, &took);
  const std::string log = read_all(child.err_fd, 1000ms);
  EXPECT_EQ(code, 0) << log;
  EXPECT_LT(took.count(), 1000);
  while (std::optional<Received> r = subscriber.receive(500ms)) {
    if (const auto* f = std::get_if<protocol::FrameMessage>(&r->message)) {
      if (f->smoothed) smoothed.push_back(f->sequence);
    }
  }
  ASSERT_EQ(smoothed.size(), T);
  for (std::uint64_t t = 0; t < T; ++t) EXPECT_EQ(smoothed[t], t);
  EXPECT_NE(log.find("stopped"), std::string::npos) << log;
  close(child.out_fd);
  close(child.err_fd);
}

std::size_t lines(const std::string& text) {
  return static_cast<std::size_t>(std::count(text.begin(), text.end(), '\n'));
}

TEST(DaemonProcess, BadConfigFailsWithOneLineAndExitCode2) {
  const std::string broken = write_temp("broken.json", "{\"lag_frames\": 5,");
  const std::string unknown = write_temp("unknown.json", "{\"lag_frame\": 5}");
  const std::string bad_value = write_temp("bad_value.json", "{\"idle_timeout_ms\": -4}");
  const std::string good = write_temp("good.json", "{\"lag_frames\": 5, \"log_level\": \"warn\"}");
  for (const std::string& file : {broken, unknown, bad_value}) {
    const RunResult result = run({"--check-config", "--config", file});
    EXPECT_EQ(result.exit_code, 2) << file;
    EXPECT_EQ(lines(result.err), 1U) << result.err;
    EXPECT_NE(result.err.find("markerfilld"), std::string::npos);
    EXPECT_TRUE(result.out.empty());
  }
  const std::string example = std::string(MARKERFILL_TEST_DATA_DIR) +
                              "/../../server/markerfilld.example.json";
  for (const std::string& file : {good, example}) {
    // --check-config binds the endpoints: ephemeral ports, so 5555 / 5556 may be in use.
    const RunResult ok = run({"--check-config", "--config", file, "--input", "tcp://127.0.0.1:*",
                              "--output", "tcp://127.0.0.1:*"});
    EXPECT_EQ(ok.exit_code, 0) << file << ": " << ok.err;
    EXPECT_TRUE(ok.err.empty()) << ok.err;
  }

  // Without --check-config a bad configuration fails the same way, before binding.
  const RunResult bad_flag = run({"--input", "tcp://127.0.0.1:*", "--lag", "-2"});
  EXPECT_EQ(bad_flag.exit_code, 2);
  EXPECT_EQ(lines(bad_flag.err), 1U) << bad_flag.err;
  const RunResult bad_endpoint = run({"--input", "nonsense://x", "--output", "tcp://127.0.0.1:*"});
  EXPECT_NE(bad_endpoint.exit_code, 0);
  EXPECT_EQ(lines(bad_endpoint.err), 1U) << bad_endpoint.err;
  for (const std::string& file : {broken, unknown, bad_value, good}) std::filesystem::remove(file);
}

}  // namespace
}  // namespace markerfill::server::test
