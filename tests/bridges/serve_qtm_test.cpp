// markerfill serve qtm against Qualisys' own clients: the C++ RT SDK (built from
// ../shared/peers/qualisys_cpp_sdk into the build tree) and the Python qtm_rt package
// (../shared/peers/qualisys_python_sdk). A real recording is replayed through a real
// in-process markerfilld; every client must get exactly the daemon's smoothed frames
// (positions to 1e-3 mm, labels, frame numbers). Skipped when ../shared is absent.
#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "child_process.hpp"
#include "markerfill/bridges/qtm_protocol.hpp"
#include "test_support.hpp"

namespace markerfill::bridges {
namespace {

using namespace std::chrono_literals;
using server::test::Recording;

const std::string peers = MARKERFILL_SHARED_PEERS_DIR;
const std::string sdk_client = QTM_SDK_CLIENT_PATH;  // empty when the SDK was not built
const std::string python_client = QTM_PYTHON_CLIENT_PATH;

// A program with stdout and stderr to `out_file` (PYTHONPATH set when given).
test::ChildProcess spawn(const std::vector<std::string>& args, const std::string& out_file,
                         const std::string& pythonpath = "") {
  test::SpawnOptions options = test::SpawnOptions::to_file(out_file);
  if (!pythonpath.empty()) options.environment.emplace_back("PYTHONPATH", pythonpath);
  return test::ChildProcess(args, options);
}

using test::free_tcp_port;
using test::read_file;
using test::wait_for_text;

// Debian's python3 when present (qtm_rt needs nothing beyond its standard library).
std::string python3() {
  return std::filesystem::exists("/usr/bin/python3") ? "/usr/bin/python3" : "python3";
}

bool have_python_sdk() {
  if (!std::filesystem::exists(peers + "/qualisys_python_sdk/qtm_rt")) return false;
  const std::string probe = "PYTHONPATH=" + peers + "/qualisys_python_sdk " + python3() +
                            " -c 'import qtm_rt' >/dev/null 2>&1";
  return std::system(probe.c_str()) == 0;
}

// What one client printed.
struct ClientOutput {
  std::vector<std::string> labels;
  std::vector<std::string> frequencies;
  std::vector<std::string> states;      // GetState answers (qtm_rt client only)
  std::vector<std::string> byte_order;  // ByteOrder answers (qtm_rt client only)
  std::size_t streaming = 0;
  struct Frame {
    std::int64_t number = 0;
    std::vector<double> values;
  };
  std::vector<Frame> frames;
  std::size_t disconnect_index = 0;  // frames before the reconnect (0 = none)
};

ClientOutput parse_client(const std::string& text) {
  ClientOutput out;
  std::istringstream lines(text);
  std::string line;
  while (std::getline(lines, line)) {
    std::istringstream words(line);
    std::string head;
    words >> head;
    if (head == "label") {
      out.labels.push_back(line.substr(6));
    } else if (head == "frequency") {
      std::string f;
      words >> f;
      out.frequencies.push_back(f);
    } else if (head == "state") {
      std::string v;
      words >> v;
      out.states.push_back(v);
    } else if (head == "byteorder") {
      out.byte_order.push_back(line.substr(10));
    } else if (head == "streaming") {
      ++out.streaming;
    } else if (head == "disconnecting") {
      out.disconnect_index = out.frames.size();
    } else if (head == "frame") {
      ClientOutput::Frame f;
      words >> f.number;
      std::string v;
      while (words >> v) f.values.push_back(std::strtod(v.c_str(), nullptr));
      out.frames.push_back(std::move(f));
    }
  }
  return out;
}

// Checks a client's frame against the daemon's: frame number, positions to 1e-3 mm (NaN where
// NaN), and the residual (the sd, NaN = none) when the client asked for 3DRes.
void expect_frame(const ClientOutput::Frame& got, const protocol::FrameMessage& want, bool residual,
                  const std::string& who) {
  ASSERT_EQ(got.number, want.source_frame) << who;
  const std::size_t per = residual ? 4 : 3;
  ASSERT_EQ(got.values.size(), per * want.marker_count()) << who << " frame " << got.number;
  for (std::size_t k = 0; k < want.marker_count(); ++k) {
    for (std::size_t a = 0; a < 3; ++a) {
      const double e = want.positions_mm[3 * k + a];
      const double g = got.values[per * k + a];
      if (std::isnan(e)) {
        EXPECT_TRUE(std::isnan(g)) << who << " frame " << got.number << " marker " << k;
      } else {
        EXPECT_NEAR(g, e, 1e-3) << who << " frame " << got.number << " marker " << k;
      }
    }
    if (residual) {
      const float e = want.has_sd() ? want.sd_mm[k] : std::nanf("");
      const double g = got.values[per * k + 3];
      if (std::isnan(e)) {
        EXPECT_TRUE(std::isnan(g)) << who << " frame " << got.number;
      } else {
        EXPECT_FLOAT_EQ(static_cast<float>(g), e) << who << " frame " << got.number;
      }
    }
  }
}

struct ClientSpec {
  std::string name;
  bool python = false;
  bool residual = false;
  long frames = 0;
  long reconnect_after = -1;
};

// A client that asks for frames and then never reads: it must not delay the others.
int connect_silent_client(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  const int small = 4096;
  setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &small, sizeof small);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  if (connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    close(fd);
    return -1;
  }
  std::vector<std::byte> packet;
  qtm::encode_text_packet(qtm::PacketType::command, "StreamFrames AllFrames 3D 3DRes", packet);
  if (send(fd, packet.data(), packet.size(), 0) != static_cast<ssize_t>(packet.size())) {
    close(fd);
    return -1;
  }
  return fd;
}

class ServeQtm : public testing::Test {
 protected:
  void SetUp() override {
    if (!std::filesystem::exists(peers)) GTEST_SKIP() << peers << " is absent";
  }

  // Replays `frames` of the tennis serve through a daemon served by `serve qtm`, with the
  // clients connected before the first frame; reconnecting clients get the second half of
  // the frames only once they streamed again.
  void run(const std::vector<ClientSpec>& specs, std::ptrdiff_t frames, bool silent_client) {
    const std::optional<Recording> recording =
        server::test::load_recording("ktk_derrick_tennis-serve-nan.c3d", frames);
    ASSERT_TRUE(recording);
    ASSERT_TRUE(recording->frames_mm.array().isNaN().any());
    server::test::DaemonThread daemon(server::test::loopback_config());
    ASSERT_TRUE(daemon.ok());
    zmq::context_t context(1);
    server::test::Subscriber subscriber(context, daemon.output(), std::vector<std::string>{"qtm/"});
    ASSERT_TRUE(subscriber.wait_until_connected(5s));

    const int port = free_tcp_port();
    const std::string base = testing::TempDir() + "serve_qtm_" + std::to_string(getpid());
    const std::string serve_file = base + ".serve";
    test::ChildProcess serve =
        spawn({MARKERFILL_PATH, "serve", "qtm", "--from", daemon.output(), "--stream", "qtm",
               "--bind", "127.0.0.1", "--port", std::to_string(port), "--status-period", "0"},
              serve_file);
    ASSERT_TRUE(wait_for_text(serve_file, "serving", 1, 10s)) << read_file(serve_file);
    std::this_thread::sleep_for(700ms);  // the subscription reaches the daemon

    server::test::Producer producer(context, daemon.input());
    producer.send_metadata("qtm", *recording);
    std::this_thread::sleep_for(300ms);

    std::vector<test::ChildProcess> pids;
    std::vector<std::string> files;
    for (const ClientSpec& s : specs) {
      const std::string file = base + "." + s.name;
      std::vector<std::string> args;
      if (s.python) {
        args = {python3(), python_client, "127.0.0.1", std::to_string(port)};
      } else {
        args = {sdk_client, "127.0.0.1", std::to_string(port - 1)};  // the SDK adds 1
      }
      args.push_back(std::to_string(s.frames));
      args.push_back(s.residual ? "3dres" : "3d");
      if (s.reconnect_after > 0) args.push_back(std::to_string(s.reconnect_after));
      pids.push_back(spawn(args, file, peers + "/qualisys_python_sdk"));
      files.push_back(file);
    }
    for (std::size_t i = 0; i < specs.size(); ++i) {
      ASSERT_TRUE(wait_for_text(files[i], "streaming", 1, 20s)) << read_file(files[i]);
    }
    int silent = -1;
    if (silent_client) {
      silent = connect_silent_client(port);
      ASSERT_GE(silent, 0);
    }
    std::this_thread::sleep_for(1s);  // StreamFrames reached the server

    const std::ptrdiff_t half = frames / 2;
    for (std::ptrdiff_t t = 0; t < frames; ++t) {
      if (t == half) {
        // Reconnecting clients stream again before the second half goes out.
        for (std::size_t i = 0; i < specs.size(); ++i) {
          if (specs[i].reconnect_after > 0) {
            ASSERT_TRUE(wait_for_text(files[i], "streaming", 2, 20s)) << read_file(files[i]);
          }
        }
        std::this_thread::sleep_for(1s);
      }
      producer.send_frame("qtm", *recording, t, static_cast<std::uint64_t>(t));
      std::this_thread::sleep_for(1ms);
    }
    producer.send_end("qtm", static_cast<std::uint64_t>(frames),
                      recording->first_frame + frames - 1);
    const server::test::Collected got =
        server::test::collect_until_eos(subscriber, "qtm", 5s, std::chrono::seconds(60));
    ASSERT_EQ(got.smoothed.size(), static_cast<std::size_t>(frames));

    for (std::size_t i = 0; i < specs.size(); ++i) {
      EXPECT_EQ(pids[i].wait_or_kill(30s), 0) << specs[i].name << ": " << read_file(files[i]);
    }
    if (silent >= 0) close(silent);
    serve.signal(SIGINT);
    EXPECT_EQ(serve.wait_or_kill(10s), 0) << read_file(serve_file);
    const std::string serve_err = read_file(serve_file);
    std::printf("%s", serve_err.c_str());
    std::remove(serve_file.c_str());

    for (std::size_t i = 0; i < specs.size(); ++i) {
      const ClientSpec& s = specs[i];
      const std::string text = read_file(files[i]);
      std::remove(files[i].c_str());
      const ClientOutput out = parse_client(text);
      const std::size_t connects = s.reconnect_after > 0 ? 2 : 1;
      ASSERT_EQ(out.labels.size(), connects * recording->names.size()) << s.name << "\n" << text;
      for (std::size_t k = 0; k < out.labels.size(); ++k) {
        EXPECT_EQ(out.labels[k], recording->names[k % recording->names.size()]) << s.name;
      }
      char rate[32];
      std::snprintf(rate, sizeof rate, "%.0f", std::round(recording->rate_hz));
      for (const std::string& f : out.frequencies) EXPECT_EQ(f, rate) << s.name;
      if (s.python) {
        // Connected after the stream's metadata: capture started (event 3).
        ASSERT_EQ(out.states.size(), connects) << s.name << "\n" << text;
        for (const std::string& v : out.states) EXPECT_EQ(v, "3") << s.name;
        for (const std::string& b : out.byte_order) {
          EXPECT_EQ(b, "Byte order is little endian") << s.name;
        }
      }
      ASSERT_EQ(out.frames.size(), static_cast<std::size_t>(s.frames)) << s.name << "\n" << text;
      if (s.reconnect_after <= 0) {
        for (std::size_t t = 0; t < out.frames.size(); ++t) {
          expect_frame(out.frames[t], got.smoothed[t], s.residual, s.name);
        }
        continue;
      }
      // Before the disconnect: the first frames; after the reconnect: a contiguous run that
      // covers the frames published once it streamed again, nothing stale or repeated.
      ASSERT_EQ(out.disconnect_index, static_cast<std::size_t>(s.reconnect_after)) << s.name;
      for (std::size_t t = 0; t < out.disconnect_index; ++t) {
        expect_frame(out.frames[t], got.smoothed[t], s.residual, s.name);
      }
      const std::int64_t first_after = out.frames[out.disconnect_index].number;
      std::size_t at = 0;
      while (at < got.smoothed.size() && got.smoothed[at].source_frame != first_after) ++at;
      ASSERT_LT(at, got.smoothed.size()) << s.name;
      EXPECT_GE(at, out.disconnect_index) << s.name;  // nothing repeated (none lost if equal)
      for (std::size_t t = out.disconnect_index; t < out.frames.size(); ++t, ++at) {
        ASSERT_LT(at, got.smoothed.size());
        expect_frame(out.frames[t], got.smoothed[at], s.residual, s.name);
      }
    }
  }
};

TEST_F(ServeQtm, QualisysCppSdkAndQtmRtGetTheDaemonsSmoothedFrames) {
  if (sdk_client.empty()) GTEST_SKIP() << "Qualisys' C++ SDK was not built";
  if (!have_python_sdk()) GTEST_SKIP() << "qtm_rt does not import with python3";
  const std::ptrdiff_t frames = 600;
  run({{"cpp3d", false, false, frames, -1},
       {"cpp3dres", false, true, frames, -1},
       {"py3d", true, false, frames, -1},
       {"py3dres", true, true, frames, -1}},
      frames, true);
}

TEST_F(ServeQtm, ClientDisconnectsMidStreamAndReconnects) {
  if (sdk_client.empty()) GTEST_SKIP() << "Qualisys' C++ SDK was not built";
  if (!have_python_sdk()) GTEST_SKIP() << "qtm_rt does not import with python3";
  const std::ptrdiff_t frames = 600;
  // After the reconnect, fewer frames than the second half: the daemon's lag decides where
  // the run starts, not the test.
  run({{"cpp_reconnect", false, false, 100 + 200, 100},
       {"py_reconnect", true, true, 100 + 200, 100},
       {"cpp_steady", false, false, frames, -1}},
      frames, false);
}

std::optional<protocol::Message> pull_next(zmq::socket_t& pull) {
  zmq::message_t m;
  if (!pull.recv(m, zmq::recv_flags::none)) return std::nullopt;
  const std::span<const std::byte> bytes(static_cast<const std::byte*>(m.data()), m.size());
  protocol::DecodeResult<protocol::Message> decoded = protocol::decode(bytes);
  if (!decoded) return std::nullopt;
  return std::move(*decoded);
}

// markerfill bridge qtm against markerfill serve qtm (itself checked by Qualisys' SDKs above):
// the frames a daemon served reach the bridge's daemon input as observed samples (positions to
// 1e-3 mm, NaN -> missing, frame numbers), an end of stream ends the bridge's run, serve qtm
// restarting is survived by reconnecting, and new labels make a new Metadata.
TEST(BridgeQtm, StreamsServeQtmFramesReconnectsAndFollowsLabelChanges) {
  const std::optional<Recording> first =
      server::test::load_recording("ktk_derrick_tennis-serve-nan.c3d", 300);
  ASSERT_TRUE(first);
  Recording second = *first;
  second.frames_mm = first->frames_mm.topRows(200);
  for (std::string& name : second.names) name = "renamed_" + name;
  server::test::DaemonThread daemon(server::test::loopback_config());
  ASSERT_TRUE(daemon.ok());
  zmq::context_t context(1);
  server::test::Subscriber subscriber(context, daemon.output(), std::vector<std::string>{"src/"});
  ASSERT_TRUE(subscriber.wait_until_connected(5s));
  zmq::socket_t pull(context, zmq::socket_type::pull);
  pull.set(zmq::sockopt::rcvtimeo, 200);
  pull.bind("tcp://127.0.0.1:*");
  const std::string pull_endpoint = pull.get(zmq::sockopt::last_endpoint);

  const int port = free_tcp_port();
  const std::string base = testing::TempDir() + "bridge_qtm_" + std::to_string(getpid());
  auto start_serve = [&](const std::string& file) {
    test::ChildProcess child =
        spawn({MARKERFILL_PATH, "serve", "qtm", "--from", daemon.output(), "--stream", "src",
               "--bind", "127.0.0.1", "--port", std::to_string(port), "--status-period", "0"},
              file);
    EXPECT_TRUE(wait_for_text(file, "serving", 1, 10s)) << read_file(file);
    std::this_thread::sleep_for(700ms);  // the subscription reaches the daemon
    return child;
  };
  test::ChildProcess serve1 = start_serve(base + ".serve1");
  const std::string bridge_file = base + ".bridge";
  test::ChildProcess bridge = spawn(
      {MARKERFILL_PATH, "bridge", "qtm", "--host", "127.0.0.1", "--port", std::to_string(port - 1),
       "--to", pull_endpoint, "--stream", "br", "--max-backoff", "0.5", "--status-period", "0"},
      bridge_file);
  ASSERT_TRUE(wait_for_text(bridge_file, "connected to QTM", 1, 10s)) << read_file(bridge_file);

  server::test::Producer producer(context, daemon.input());
  auto play = [&](const Recording& r, std::uint32_t version) {
    producer.send_metadata("src", r, version);
    std::this_thread::sleep_for(1s);  // the bridge re-reads the parameters
    for (std::ptrdiff_t t = 0; t < r.frames_mm.rows(); ++t) {
      producer.send_frame("src", r, t, static_cast<std::uint64_t>(t), version);
      std::this_thread::sleep_for(2ms);
    }
    producer.send_end("src", static_cast<std::uint64_t>(r.frames_mm.rows()),
                      r.first_frame + r.frames_mm.rows() - 1);
    return server::test::collect_until_eos(subscriber, "src", 5s, std::chrono::seconds(60));
  };
  // What the bridge sent, until its end of stream.
  struct Run {
    std::vector<protocol::MetadataMessage> metadata;
    std::vector<protocol::FrameMessage> frames;
    bool ended = false;
  };
  auto collect_run = [&]() {
    Run run;
    const auto deadline = std::chrono::steady_clock::now() + 30s;
    while (!run.ended && std::chrono::steady_clock::now() < deadline) {
      std::optional<protocol::Message> m = pull_next(pull);
      if (!m) continue;
      if (auto* meta = std::get_if<protocol::MetadataMessage>(&*m)) run.metadata.push_back(*meta);
      if (auto* f = std::get_if<protocol::FrameMessage>(&*m)) run.frames.push_back(*f);
      if (std::holds_alternative<protocol::EndOfStreamMessage>(*m)) run.ended = true;
    }
    return run;
  };
  auto expect_run = [&](const Run& run, const server::test::Collected& served, const Recording& r) {
    ASSERT_TRUE(run.ended) << read_file(bridge_file);
    ASSERT_FALSE(run.metadata.empty());
    EXPECT_EQ(run.metadata.front().marker_names, r.names);
    EXPECT_EQ(run.metadata.front().rate_hz, std::round(r.rate_hz));
    ASSERT_EQ(run.frames.size(), served.smoothed.size()) << read_file(bridge_file);
    for (std::size_t i = 0; i < run.frames.size(); ++i) {
      const protocol::FrameMessage& b = run.frames[i];
      const protocol::FrameMessage& s = served.smoothed[i];
      EXPECT_EQ(b.sequence, i);
      EXPECT_EQ(b.source_frame, s.source_frame);
      EXPECT_EQ(b.metadata_version, run.metadata.front().metadata_version);
      ASSERT_EQ(b.marker_count(), s.marker_count());
      for (std::size_t k = 0; k < b.marker_count(); ++k) {
        const bool finite = std::isfinite(s.positions_mm[3 * k]);
        EXPECT_EQ(b.states[k],
                  finite ? protocol::MarkerState::observed : protocol::MarkerState::missing);
        for (std::size_t a = 0; a < 3 && finite; ++a) {
          EXPECT_NEAR(b.positions_mm[3 * k + a], s.positions_mm[3 * k + a], 1e-3);
        }
      }
    }
  };

  const server::test::Collected served1 = play(*first, 1);
  const Run run1 = collect_run();
  expect_run(run1, served1, *first);

  // serve qtm restarts: the bridge reconnects; the new labels come as a new Metadata.
  serve1.signal(SIGINT);
  EXPECT_EQ(serve1.wait_or_kill(10s), 0);
  test::ChildProcess serve2 = start_serve(base + ".serve2");
  ASSERT_TRUE(wait_for_text(bridge_file, "connected to QTM", 2, 10s)) << read_file(bridge_file);
  const server::test::Collected served2 = play(second, 2);
  const Run run2 = collect_run();
  expect_run(run2, served2, second);
  ASSERT_FALSE(run2.metadata.empty());
  EXPECT_GT(run2.metadata.front().metadata_version, run1.metadata.front().metadata_version);

  bridge.signal(SIGINT);
  EXPECT_EQ(bridge.wait_or_kill(10s), 0) << read_file(bridge_file);
  serve2.signal(SIGINT);
  EXPECT_EQ(serve2.wait_or_kill(10s), 0);
  std::printf("%s", read_file(bridge_file).c_str());
  for (const char* suffix : {".serve1", ".serve2", ".bridge"}) {
    std::remove((base + suffix).c_str());
  }
}

// Smooth synthetic trajectories of `markers` markers M0, M1, ...
Recording synthetic_recording(int markers, int frames, double rate_hz) {
  Recording recording;
  for (int k = 0; k < markers; ++k) {
    std::string name = "M";
    name.append(std::to_string(k));
    recording.names.push_back(std::move(name));
  }
  recording.rate_hz = rate_hz;
  recording.first_frame = 0;
  recording.frames_mm.resize(frames, 3 * markers);
  for (int t = 0; t < frames; ++t) {
    for (int k = 0; k < 3 * markers; ++k) {
      recording.frames_mm(t, k) = 500.0 * std::sin(0.01 * t + 0.1 * k) + 10.0 * k;
    }
  }
  return recording;
}

// serve qtm reads the daemon's socket on its I/O thread, woken by ZMQ_FD, which signals only
// once for everything that arrived meanwhile: a backlog (serve qtm stopped while the daemon
// published 300 frames, far more than one handler's turn) must reach the client whole, in
// order, with nothing left behind until a later message.
TEST(ServeQtmFeed, ABacklogOfDaemonFramesReachesTheClientWhole) {
  constexpr int frames = 300;
  const Recording recording = synthetic_recording(20, frames, 240.0);
  server::test::DaemonThread daemon(server::test::loopback_config());
  ASSERT_TRUE(daemon.ok());
  zmq::context_t context(1);
  const int port = free_tcp_port();
  const std::string serve_file =
      testing::TempDir() + "serve_qtm_backlog_" + std::to_string(getpid());
  test::ChildProcess serve =
      spawn({MARKERFILL_PATH, "serve", "qtm", "--from", daemon.output(), "--stream", "burst",
             "--live", "--bind", "127.0.0.1", "--port", std::to_string(port), "--queue-frames",
             "1000", "--status-period", "0"},
            serve_file);
  ASSERT_TRUE(wait_for_text(serve_file, "serving", 1, 10s)) << read_file(serve_file);
  std::this_thread::sleep_for(700ms);  // subscribed, past the daemon's join window
  server::test::Producer producer(context, daemon.input());
  producer.send_metadata("burst", recording);
  std::this_thread::sleep_for(300ms);

  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  ASSERT_EQ(connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  timeval timeout{0, 200000};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);
  std::vector<std::byte> command;
  qtm::encode_text_packet(qtm::PacketType::command, "StreamFrames AllFrames 3D", command);
  ASSERT_EQ(send(fd, command.data(), command.size(), 0), static_cast<ssize_t>(command.size()));
  std::this_thread::sleep_for(300ms);

  ASSERT_TRUE(serve.running());
  serve.signal(SIGSTOP);
  for (int t = 0; t < frames; ++t) producer.send_frame("burst", recording, t, t);
  std::this_thread::sleep_for(300ms);  // all of it published and queued towards serve qtm
  ASSERT_TRUE(serve.running());
  serve.signal(SIGCONT);

  std::vector<std::uint32_t> received;
  std::vector<std::byte> buffer(1 << 20);
  std::size_t used = 0;
  const auto deadline = std::chrono::steady_clock::now() + 10s;
  while (received.size() < frames && std::chrono::steady_clock::now() < deadline) {
    const ssize_t n = recv(fd, buffer.data() + used, buffer.size() - used, 0);
    if (n == 0) break;
    if (n < 0) continue;
    used += static_cast<std::size_t>(n);
    std::size_t at = 0;
    while (true) {
      auto next =
          qtm::next_packet(std::span<const std::byte>(buffer).subspan(at, used - at), 1U << 20);
      if (!next || !next->has_value()) break;
      if (const auto f = qtm::decode_data(**next)) received.push_back(f->frame_number);
      at += (*next)->size_bytes;
    }
    std::memmove(buffer.data(), buffer.data() + at, used - at);
    used -= at;
  }
  close(fd);
  serve.signal(SIGINT);
  EXPECT_EQ(serve.wait_or_kill(10s), 0) << read_file(serve_file);
  ASSERT_EQ(received.size(), static_cast<std::size_t>(frames)) << read_file(serve_file);
  for (int t = 0; t < frames; ++t) EXPECT_EQ(received[t], static_cast<std::uint32_t>(t));
  std::remove(serve_file.c_str());
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
}

std::int64_t wall_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// Added latency of the QTM hop (daemon's live publication -> a QTM client's receipt of the
// data packet) beside the daemon's own (receipt -> live publication), at 240 Hz x 100 markers
// for 10 s. The client is a blocking TCP reader here using our decoder. Not in CI:
// build/tests/bridges/bridges_serve_qtm_test --gtest_also_run_disabled_tests
//   --gtest_filter='*HopLatency*'
TEST(ServeQtmBench, DISABLED_HopLatencyAt240HzWith100Markers) {
  constexpr int markers = 100;
  constexpr double rate_hz = 240.0;
  constexpr int frames = 2400;
  const Recording recording = synthetic_recording(markers, frames, rate_hz);
  server::test::DaemonThread daemon(server::test::loopback_config());
  ASSERT_TRUE(daemon.ok());
  zmq::context_t context(1);
  server::test::Subscriber subscriber(context, daemon.output(),
                                      std::vector<std::string>{"bench/live"});
  ASSERT_TRUE(subscriber.wait_until_connected(5s));
  const int port = free_tcp_port();
  const std::string serve_file = testing::TempDir() + "serve_qtm_bench_" + std::to_string(getpid());
  test::ChildProcess serve = spawn(
      {MARKERFILL_PATH, "serve", "qtm", "--from", daemon.output(), "--stream", "bench", "--live",
       "--bind", "127.0.0.1", "--port", std::to_string(port), "--status-period", "0"},
      serve_file);
  ASSERT_TRUE(wait_for_text(serve_file, "serving", 1, 10s)) << read_file(serve_file);
  std::this_thread::sleep_for(700ms);
  server::test::Producer producer(context, daemon.input());
  producer.send_metadata("bench", recording);
  std::this_thread::sleep_for(300ms);

  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  ASSERT_EQ(connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  std::vector<std::byte> command;
  qtm::encode_text_packet(qtm::PacketType::command, "StreamFrames AllFrames 3D", command);
  ASSERT_EQ(send(fd, command.data(), command.size(), 0), static_cast<ssize_t>(command.size()));
  std::this_thread::sleep_for(300ms);

  // Written by one thread each, read after both joined.
  std::vector<std::int64_t> published_ns(frames, 0);
  std::vector<double> daemon_ms;
  std::vector<std::int64_t> client_ns(frames, 0);
  std::atomic<bool> sending_done{false};
  std::thread subscriber_thread([&] {
    std::optional<std::chrono::steady_clock::time_point> stop_at;
    while (!stop_at || std::chrono::steady_clock::now() < *stop_at) {
      if (!stop_at && sending_done) stop_at = std::chrono::steady_clock::now() + 2s;
      std::optional<server::test::Received> r = subscriber.receive(100ms);
      if (!r) continue;
      if (const auto* f = std::get_if<protocol::FrameMessage>(&r->message)) {
        const auto i = static_cast<std::size_t>(f->source_frame);
        if (i < published_ns.size()) {
          published_ns[i] = f->publish_time_ns;
          daemon_ms.push_back(static_cast<double>(f->publish_time_ns - f->receive_time_ns) / 1e6);
        }
      }
    }
  });
  std::thread client_thread([&] {
    timeval timeout{0, 200000};
    setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);
    std::vector<std::byte> buffer(1 << 20);
    std::size_t used = 0;
    std::optional<std::chrono::steady_clock::time_point> stop_at;
    while (!stop_at || std::chrono::steady_clock::now() < *stop_at) {
      if (!stop_at && sending_done) stop_at = std::chrono::steady_clock::now() + 2s;
      const ssize_t n = recv(fd, buffer.data() + used, buffer.size() - used, 0);
      if (n <= 0) continue;
      const std::int64_t now = wall_ns();
      used += static_cast<std::size_t>(n);
      std::size_t at = 0;
      while (true) {
        auto next =
            qtm::next_packet(std::span<const std::byte>(buffer).subspan(at, used - at), 1U << 20);
        if (!next || !next->has_value()) break;
        if (const auto f = qtm::decode_data(**next); f && f->frame_number < frames) {
          client_ns[f->frame_number] = now;
        }
        at += (*next)->size_bytes;
      }
      std::memmove(buffer.data(), buffer.data() + at, used - at);
      used -= at;
    }
  });
  const auto start = std::chrono::steady_clock::now();
  for (int t = 0; t < frames; ++t) {
    std::this_thread::sleep_until(
        start + std::chrono::microseconds(static_cast<std::int64_t>(t * 1e6 / rate_hz)));
    producer.send_frame("bench", recording, t, static_cast<std::uint64_t>(t));
  }
  sending_done = true;
  subscriber_thread.join();
  client_thread.join();
  close(fd);
  serve.signal(SIGINT);
  EXPECT_EQ(serve.wait_or_kill(10s), 0) << read_file(serve_file);
  std::vector<double> hop_ms;
  for (int t = 0; t < frames; ++t) {
    if (published_ns[t] != 0 && client_ns[t] != 0) {
      hop_ms.push_back(static_cast<double>(client_ns[t] - published_ns[t]) / 1e6);
    }
  }
  std::printf(
      "qtm hop (daemon live publication -> QTM client receipt): p50 %.3f ms, p99 %.3f ms "
      "(%zu frames)\n",
      percentile(hop_ms, 0.5), percentile(hop_ms, 0.99), hop_ms.size());
  std::printf(
      "daemon (receipt -> live publication):                     p50 %.3f ms, p99 %.3f "
      "ms\n",
      percentile(daemon_ms, 0.5), percentile(daemon_ms, 0.99));
  // Late frames: how many reached the client together with the frame after them.
  int late = 0;
  int with_next = 0;
  for (int t = 0; t + 1 < frames; ++t) {
    if (published_ns[t] == 0 || client_ns[t] == 0 || client_ns[t] - published_ns[t] < 2'000'000) {
      continue;
    }
    ++late;
    if (client_ns[t + 1] != 0 && client_ns[t + 1] - client_ns[t] < 500'000) ++with_next;
  }
  std::printf("frames later than 2 ms: %d, of which %d arrived with the next frame\n", late,
              with_next);
  std::printf("%s", read_file(serve_file).c_str());
  std::remove(serve_file.c_str());
  EXPECT_EQ(hop_ms.size(), static_cast<std::size_t>(frames));
}

}  // namespace
}  // namespace markerfill::bridges
