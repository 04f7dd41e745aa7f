// The real markerfilld binary as a subprocess: SIGTERM mid-stream, and bad configurations.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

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
      if (took)
        *took = std::chrono::duration_cast<std::chrono::milliseconds>(SteadyClock::now() - start);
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
  const std::filesystem::path path = std::filesystem::temp_directory_path() /
                                     ("markerfilld_test_" + std::to_string(getpid()) + "_" + name);
  std::ofstream(path) << text;
  return path.string();
}

struct Endpoints {
  std::string input;
  std::string output;
  std::string first_line;
};

// "... listening input=<endpoint> output=<endpoint> session=..." (no std::regex: GCC 12
// -Wmaybe-uninitialized false positive inside <regex> under the sanitizers).
Endpoints read_endpoints(const Child& child) {
  Endpoints out;
  out.first_line = read_line(child.err_fd, 10s);
  auto field = [&out](const std::string& key) {
    const std::size_t at = out.first_line.find(key);
    if (at == std::string::npos) return std::string();
    const std::size_t start = at + key.size();
    return out.first_line.substr(start, out.first_line.find(' ', start) - start);
  };
  out.input = field("listening input=");
  out.output = field(" output=");
  return out;
}

// Resident set of a process, bytes (VmRSS of /proc/<pid>/status); 0 when unreadable.
std::int64_t resident_bytes(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stoll(line.substr(6)) * 1024;
  }
  return 0;
}

TEST(DaemonProcess, SigtermMidStreamPublishesEverySmoothedFrameAndExitsZeroWithinOneSecond) {
  const std::optional<Recording> recording =
      load_recording("ktk_derrick_tennis-serve-nan.c3d", 300);
  ASSERT_TRUE(recording);
  Child child = spawn({"--input", "tcp://127.0.0.1:*", "--output", "tcp://127.0.0.1:*",
                       "--status-interval-ms", "60000"});
  ASSERT_GT(child.pid, 0);
  const Endpoints endpoints = read_endpoints(child);
  if (endpoints.input.empty() || endpoints.output.empty()) {
    wait_exit(child.pid, 10ms, nullptr);
    FAIL() << "first log line: " << endpoints.first_line;
  }
  const std::string& input = endpoints.input;
  const std::string& output = endpoints.output;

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

TEST(DaemonProcess, StalledSubscriberIsIsolatedAndDaemonMemoryStaysBounded) {
  const std::optional<Recording> recording = load_recording("ktk_derrick_tennis-serve-nan.c3d");
  ASSERT_TRUE(recording);
  // A small explicit high-water mark so the bound is a few MB: a stalled subscriber's pipe
  // holds at most 5 000 messages (~5.5 MB of 39-marker frames). It must hold one pass of both
  // topics (2 × 1 092 messages) with room to spare, or the healthy subscriber, which drains
  // between passes, loses frames on a loaded machine (seen with 2 000 in CI). No periodic status:
  // nobody reads the daemon's log pipe during the test. No refits: delivery is what is tested, and
  // refits at max rate would make the run long.
  Child child = spawn({"--input", "tcp://127.0.0.1:*", "--output", "tcp://127.0.0.1:*",
                       "--output-hwm", "5000", "--status-interval-ms", "60000", "--no-refit"});
  ASSERT_GT(child.pid, 0);
  close(child.out_fd);
  zmq::context_t context;
  const Endpoints endpoints = read_endpoints(child);
  if (endpoints.input.empty() || endpoints.output.empty()) {
    wait_exit(child.pid, 10ms, nullptr);
    FAIL() << "first log line: " << endpoints.first_line;
  }
  Subscriber healthy(context, endpoints.output, {"stall/"});
  ASSERT_TRUE(healthy.wait_until_connected(5s));
  // The stalled subscriber: tiny receive buffers and it never reads after connecting.
  zmq::socket_t stalled(context, zmq::socket_type::sub);
  stalled.set(zmq::sockopt::linger, 0);
  stalled.set(zmq::sockopt::rcvhwm, 10);
  stalled.set(zmq::sockopt::rcvbuf, 4096);
  stalled.set(zmq::sockopt::subscribe, "stall/");
  stalled.set(zmq::sockopt::subscribe, std::string(protocol::daemon_status_topic));
  stalled.connect(endpoints.output);
  zmq::message_t ignored;
  stalled.set(zmq::sockopt::rcvtimeo, 5000);
  ASSERT_TRUE(
      stalled.recv(ignored).has_value());  // connected: the daemon answered its subscription

  Producer producer(context, endpoints.input);
  producer.send_metadata("stall", *recording);
  const auto rows = static_cast<std::uint64_t>(recording->frames_mm.rows());
  constexpr std::uint64_t passes = 12;  // ~13 000 frames, ~26 000 frame messages per subscriber
  std::uint64_t live = 0;
  std::uint64_t smoothed = 0;
  std::uint64_t gaps = 0;
  std::int64_t rss_after_first_pass = 0;
  auto take = [&](const Received& r) {
    if (const auto* f = std::get_if<protocol::FrameMessage>(&r.message)) {
      std::uint64_t& next = f->smoothed ? smoothed : live;
      if (f->sequence != next) ++gaps;
      next = f->sequence + 1;
    }
  };
  for (std::uint64_t pass = 0; pass < passes; ++pass) {
    for (std::uint64_t t = 0; t < rows; ++t) {
      producer.send_frame("stall", *recording, static_cast<std::ptrdiff_t>(t), pass * rows + t);
    }
    // The healthy subscriber keeps up: it drains what has arrived before the next pass.
    while (live < (pass + 1) * rows) {
      std::optional<Received> r = healthy.receive(5s);
      if (!r) break;
      take(*r);
    }
    if (pass == 0) rss_after_first_pass = resident_bytes(child.pid);
  }
  const std::uint64_t total = passes * rows;
  producer.send_end("stall", total, 0);
  bool eos = false;
  while (!eos) {
    std::optional<Received> r = healthy.receive(5s);
    if (!r) break;
    take(*r);
    eos = std::holds_alternative<protocol::EndOfStreamMessage>(r->message);
  }
  const std::int64_t rss_end = resident_bytes(child.pid);
  EXPECT_TRUE(eos);
  EXPECT_EQ(live, total);
  EXPECT_EQ(smoothed, total);
  EXPECT_EQ(gaps, 0U);
  // What the stalled subscriber did not take would be ~26 000 messages of ~1.1 KB (~28 MB)
  // with an unbounded pipe; bounded, the daemon grows by well under that.
  ASSERT_GT(rss_after_first_pass, 0);
#if !defined(__SANITIZE_ADDRESS__)
  // (AddressSanitizer's quarantine keeps freed memory resident: no bound to check there.)
  EXPECT_LT(rss_end - rss_after_first_pass, std::int64_t{12} << 20)
      << "RSS " << rss_after_first_pass << " -> " << rss_end;
#else
  (void)rss_end;
#endif
  kill(child.pid, SIGTERM);
  EXPECT_EQ(wait_exit(child.pid, 3000ms, nullptr), 0);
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
  const std::string example =
      std::string(MARKERFILL_TEST_DATA_DIR) + "/../../server/markerfilld.example.json";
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
