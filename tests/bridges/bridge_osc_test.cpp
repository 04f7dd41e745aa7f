// markerfill bridge osc against a real in-process markerfilld, with liblo's own oscdump as the
// OSC receiver: every bundle carries the daemon's frame (timetag = capture time, one message
// per marker, x y z state sd), checked against what the daemon published.
#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "child_process.hpp"
#include "test_support.hpp"

namespace markerfill::bridges {
namespace {

using namespace std::chrono_literals;

// `program` (on PATH unless it has a '/') with stdout and stderr to `out_file`.
test::ChildProcess spawn(const std::string& program, const std::vector<std::string>& args,
                         const std::string& out_file) {
  std::vector<std::string> argv = args;
  argv.insert(argv.begin(), program);
  return test::ChildProcess(argv, test::SpawnOptions::to_file(out_file));
}

bool have_oscdump() {
  return std::system("command -v oscdump >/dev/null 2>&1") == 0;
}

struct DumpedMessage {
  std::string timetag;  // "xxxxxxxx.xxxxxxxx" as oscdump prints it
  std::string address;
  std::string types;
  std::vector<std::string> args;
};

std::vector<DumpedMessage> parse_oscdump(const std::string& text) {
  std::vector<DumpedMessage> out;
  std::istringstream lines(text);
  std::string line;
  while (std::getline(lines, line)) {
    std::istringstream words(line);
    DumpedMessage m;
    if (!(words >> m.timetag >> m.address >> m.types)) continue;
    if (m.address.empty() || m.address[0] != '/') continue;
    std::string a;
    while (words >> a) {
      if (a.size() >= 2 && a.front() == '"' && a.back() == '"') a = a.substr(1, a.size() - 2);
      m.args.push_back(a);
    }
    out.push_back(std::move(m));
  }
  return out;
}

std::string timetag_text(std::int64_t unix_ns) {
  const auto ns = static_cast<std::uint64_t>(unix_ns);
  const auto sec = static_cast<std::uint32_t>(ns / 1'000'000'000ULL + 2208988800ULL);
  const auto frac = static_cast<std::uint32_t>(((ns % 1'000'000'000ULL) << 32) / 1'000'000'000ULL);
  char text[32];
  std::snprintf(text, sizeof text, "%08x.%08x", sec, frac);
  return text;
}

TEST(BridgeOsc, OscdumpReceivesOneBundlePerDaemonFrame) {
  if (!have_oscdump()) GTEST_SKIP() << "oscdump (liblo-tools) is not installed";
  server::test::Recording recording;
  recording.names = {"RaceQuad:Marker1", "L knee", "a/b"};
  recording.rate_hz = 120.0;
  const std::ptrdiff_t frames = 240;
  recording.frames_mm.resize(frames, 9);
  for (std::ptrdiff_t t = 0; t < frames; ++t) {
    for (std::ptrdiff_t k = 0; k < 3; ++k) {
      const double phase = 0.05 * static_cast<double>(t) + static_cast<double>(k);
      recording.frames_mm(t, 3 * k + 0) = 100.0 * std::cos(phase) + 10.0 * static_cast<double>(k);
      recording.frames_mm(t, 3 * k + 1) = 100.0 * std::sin(phase);
      recording.frames_mm(t, 3 * k + 2) = 1000.0 + static_cast<double>(t);
    }
    if (t >= 100 && t < 110) {  // a gap in "L knee"
      for (int a = 0; a < 3; ++a) recording.frames_mm(t, 3 + a) = std::nan("");
    }
  }
  server::test::DaemonThread daemon(server::test::loopback_config());
  ASSERT_TRUE(daemon.ok());
  zmq::context_t context(1);
  server::test::Subscriber subscriber(context, daemon.output(), std::vector<std::string>{"osc/"});
  ASSERT_TRUE(subscriber.wait_until_connected(5s));

  const int port = test::free_udp_port();
  const std::string dump_file = testing::TempDir() + "oscdump_" + std::to_string(getpid());
  const std::string bridge_file = dump_file + ".bridge";
  test::ChildProcess dump = spawn("oscdump", {"-L", std::to_string(port)}, dump_file);
  std::this_thread::sleep_for(300ms);
  test::ChildProcess bridge =
      spawn(MARKERFILL_PATH,
            {"bridge", "osc", "--from", daemon.output(), "--stream", "osc", "--to",
             "udp://127.0.0.1:" + std::to_string(port), "--live", "--status-period", "0"},
            bridge_file);
  std::this_thread::sleep_for(700ms);  // the bridge's subscription reaches the daemon

  server::test::Producer producer(context, daemon.input());
  producer.send_metadata("osc", recording);
  std::this_thread::sleep_for(100ms);
  for (std::ptrdiff_t t = 0; t < frames; ++t) {
    producer.send_frame("osc", recording, t, static_cast<std::uint64_t>(t));
    std::this_thread::sleep_for(1ms);
  }
  producer.send_end("osc", frames, recording.first_frame + frames - 1);
  const server::test::Collected got =
      server::test::collect_until_eos(subscriber, "osc", 3s, std::chrono::seconds(20));
  ASSERT_EQ(got.live.size(), static_cast<std::size_t>(frames));
  std::this_thread::sleep_for(500ms);
  bridge.signal(SIGINT);
  EXPECT_EQ(bridge.wait_or_kill(10s), 0) << test::read_file(bridge_file);
  std::this_thread::sleep_for(200ms);
  dump.signal(SIGTERM);
  dump.wait_or_kill(5s);

  const std::vector<DumpedMessage> dumped = parse_oscdump(test::read_file(dump_file));
  std::remove(dump_file.c_str());
  const std::string bridge_err = test::read_file(bridge_file);
  std::remove(bridge_file.c_str());
  // Per frame: the frame message and one message per marker, sharing the bundle's timetag.
  ASSERT_EQ(dumped.size(), static_cast<std::size_t>(frames) * 4) << bridge_err;
  const std::vector<std::string> addresses = {"/markerfill/osc/RaceQuad:Marker1",
                                              "/markerfill/osc/L_knee", "/markerfill/osc/a_b"};
  for (std::size_t i = 0; i < static_cast<std::size_t>(frames); ++i) {
    const protocol::FrameMessage& f = got.live[i];
    const DumpedMessage& head = dumped[4 * i];
    EXPECT_EQ(head.address, "/markerfill/osc/frame");
    EXPECT_EQ(head.types, "hh");
    ASSERT_EQ(head.args.size(), 2u);
    EXPECT_EQ(head.args[0], std::to_string(f.source_frame));
    EXPECT_EQ(head.args[1], std::to_string(f.sequence));
    EXPECT_EQ(head.timetag, timetag_text(f.capture_time_ns)) << i;
    for (std::size_t k = 0; k < 3; ++k) {
      const DumpedMessage& m = dumped[4 * i + 1 + k];
      EXPECT_EQ(m.timetag, head.timetag);
      EXPECT_EQ(m.address, addresses[k]);
      EXPECT_EQ(m.types, "fffsf");
      ASSERT_EQ(m.args.size(), 5u);
      for (std::size_t a = 0; a < 3; ++a) {
        const double expected = f.positions_mm[3 * k + a];
        if (std::isnan(expected)) {
          EXPECT_EQ(m.args[a], "nan") << i << " " << k;
        } else {
          EXPECT_NEAR(std::stod(m.args[a]), expected, 1e-3) << i << " " << k;
        }
      }
      EXPECT_EQ(m.args[3], protocol::to_string(f.states[k]));
      const double sd = f.has_sd() ? static_cast<double>(f.sd_mm[k]) : std::nan("");
      if (std::isnan(sd)) {
        EXPECT_EQ(m.args[4], "nan");
      } else {
        EXPECT_NEAR(std::stod(m.args[4]), sd, 1e-4);
      }
    }
  }
  EXPECT_NE(bridge_err.find("240 frames in, 240 bundles sent"), std::string::npos) << bridge_err;
}

TEST(BridgeOsc, BadReceiverIsAUsageError) {
  const std::string out = testing::TempDir() + "osc_usage_" + std::to_string(getpid());
  test::ChildProcess p = spawn(
      MARKERFILL_PATH,
      {"bridge", "osc", "--from", "tcp://127.0.0.1:9", "--stream", "s", "--to", "127.0.0.1:9000"},
      out);
  EXPECT_EQ(p.wait_or_kill(10s), 2);
  EXPECT_NE(test::read_file(out).find("is not udp://HOST:PORT"), std::string::npos)
      << test::read_file(out);
  std::remove(out.c_str());
}

}  // namespace
}  // namespace markerfill::bridges
