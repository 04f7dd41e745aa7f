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

#include "child_process.hpp"
#include "test_support.hpp"

namespace markerfill::server::test {
namespace {

using namespace std::chrono_literals;
using SteadyClock = std::chrono::steady_clock;
using markerfill::test::ChildProcess;
using markerfill::test::read_all;
using markerfill::test::read_line;
using markerfill::test::SpawnOptions;

// markerfilld with its stdout and stderr on pipes.
ChildProcess spawn(const std::vector<std::string>& args) {
  std::vector<std::string> argv = args;
  argv.insert(argv.begin(), MARKERFILLD_PATH);
  return ChildProcess(argv, SpawnOptions::pipes());
}

struct RunResult {
  int exit_code = -1;
  std::string out;
  std::string err;
};

RunResult run(const std::vector<std::string>& args) {
  ChildProcess child = spawn(args);
  RunResult result;
  if (!child.running()) return result;
  result.out = read_all(child.out_fd(), 5000ms);
  result.err = read_all(child.err_fd(), 5000ms);
  result.exit_code = child.wait_or_kill(5000ms);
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
Endpoints read_endpoints(const ChildProcess& child) {
  Endpoints out;
  out.first_line = read_line(child.err_fd(), 10s);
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
  ChildProcess child = spawn({"--input", "tcp://127.0.0.1:*", "--output", "tcp://127.0.0.1:*",
                              "--status-interval-ms", "60000"});
  ASSERT_TRUE(child.running());
  const Endpoints endpoints = read_endpoints(child);
  if (endpoints.input.empty() || endpoints.output.empty()) {
    child.wait_or_kill(10ms);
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

  const auto signalled = SteadyClock::now();
  child.signal(SIGTERM);
  const int code = child.wait_or_kill(3000ms);
  const auto took =
      std::chrono::duration_cast<std::chrono::milliseconds>(SteadyClock::now() - signalled);
  const std::string log = read_all(child.err_fd(), 1000ms);
  EXPECT_EQ(code, 0) << log;
#if defined(MARKERFILL_SANITIZED)
  // TSan's process teardown alone takes about a second after the daemon has stopped.
  EXPECT_LT(took.count(), 2500);
#else
  EXPECT_LT(took.count(), 1000);
#endif
  while (std::optional<Received> r = subscriber.receive(500ms)) {
    if (const auto* f = std::get_if<protocol::FrameMessage>(&r->message)) {
      if (f->smoothed) smoothed.push_back(f->sequence);
    }
  }
  ASSERT_EQ(smoothed.size(), T);
  for (std::uint64_t t = 0; t < T; ++t) EXPECT_EQ(smoothed[t], t);
  EXPECT_NE(log.find("stopped"), std::string::npos) << log;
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
  ChildProcess child =
      spawn({"--input", "tcp://127.0.0.1:*", "--output", "tcp://127.0.0.1:*", "--output-hwm",
             "5000", "--status-interval-ms", "60000", "--no-refit"});
  ASSERT_TRUE(child.running());
  zmq::context_t context;
  const Endpoints endpoints = read_endpoints(child);
  if (endpoints.input.empty() || endpoints.output.empty()) {
    child.wait_or_kill(10ms);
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
    if (pass == 0) rss_after_first_pass = resident_bytes(child.pid());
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
  const std::int64_t rss_end = resident_bytes(child.pid());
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
  child.signal(SIGTERM);
  EXPECT_EQ(child.wait_or_kill(3000ms), 0);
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
