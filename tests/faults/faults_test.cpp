// Fault suite (ctest label `faults`, issue 9): the real markerfilld and markerfill binaries on
// loopback, each test injecting one hostile or careless input and checking what comes out.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <vector>
#include <zmq.hpp>

#include "child_process.hpp"
#include "markerfill/keys/curve_keys.hpp"
#include "markerfill/protocol/codec.hpp"
#include "markerfill/protocol/topic.hpp"
#include "markerfill/server/clock.hpp"
#include "test_support.hpp"

namespace markerfill::server::test {
namespace {

using namespace std::chrono_literals;
using SteadyClock = std::chrono::steady_clock;
namespace fs = std::filesystem;
using markerfill::test::ChildOutput;
using markerfill::test::ChildProcess;
using markerfill::test::read_until;
using markerfill::test::SpawnOptions;

const std::string tennis = "ktk_derrick_tennis-serve-nan.c3d";

// ---- processes ---------------------------------------------------------------------------

// `program` with stdout to /dev/null and stderr on a pipe; `address_space_bytes` > 0: under
// that RLIMIT_AS (as `prlimit --as`).
ChildProcess spawn(const std::string& program, const std::vector<std::string>& args,
                   rlim_t address_space_bytes = 0) {
  std::vector<std::string> argv = args;
  argv.insert(argv.begin(), program);
  SpawnOptions options;
  options.out = ChildOutput::null;
  options.err = ChildOutput::pipe;
  options.address_space_bytes = address_space_bytes;
  return ChildProcess(argv, options);
}

struct Finished {
  int exit_code = -1;  // -1: still running at the timeout (killed), 128+n: signal n
  std::string err;
};

// Reads its stderr while it runs (a full pipe would block it).
Finished wait_child(ChildProcess& child, std::chrono::milliseconds timeout) {
  Finished result;
  const auto deadline = SteadyClock::now() + timeout;
  std::optional<int> code;
  while (!code && SteadyClock::now() < deadline) {
    result.err += read_until(child.err_fd(), "\x01never", 20ms);
    code = child.wait(0ms);
  }
  result.exit_code = code ? *code : child.wait_or_kill(0ms);
  result.err += read_until(child.err_fd(), "\x01never", 50ms);
  return result;
}

Finished run(const std::string& program, const std::vector<std::string>& args,
             std::chrono::milliseconds timeout = 60s, rlim_t address_space_bytes = 0) {
  ChildProcess child = spawn(program, args, address_space_bytes);
  return wait_child(child, timeout);
}

// markerfilld on ephemeral loopback ports (or the given ones); SIGTERM on destruction.
class Daemon {
 public:
  explicit Daemon(std::vector<std::string> args, const std::string& input = "tcp://127.0.0.1:*",
                  const std::string& output = "tcp://127.0.0.1:*") {
    const std::vector<std::string> base = {
        "--input", input,      "--output", output,         "--status-interval-ms",
        "200",     "--warmup", "30",       "--output-hwm", "0"};
    args.insert(args.begin(), base.begin(), base.end());
    child_ = spawn(MARKERFILLD_PATH, args);
    log_ = read_until(child_.err_fd(), "listening", 10s);
    log_ += read_until(child_.err_fd(), "\n", 2s);
    const std::size_t in = log_.find("input=");
    const std::size_t out = log_.find(" output=");
    const std::size_t end = log_.find(" session=");
    if (in == std::string::npos || out == std::string::npos || end == std::string::npos) return;
    input_ = log_.substr(in + 6, out - in - 6);
    output_ = log_.substr(out + 8, end - out - 8);
  }
  ~Daemon() {
    if (child_.running() && !stopped_) (void)stop();
  }
  Finished stop() {
    stopped_ = true;
    child_.signal(SIGTERM);
    return finish();
  }
  // As a crash or the OOM killer would: no flush, no final status.
  Finished kill9() {
    stopped_ = true;
    child_.signal(SIGKILL);
    return finish();
  }
  // Keeps reading the daemon's log from now on (kept for stop()), so a chatty daemon never
  // blocks on a full stderr pipe.
  void drain_log() {
    drain_ = std::thread([this] {
      char buffer[4096];
      while (true) {
        const ssize_t n = read(child_.err_fd(), buffer, sizeof buffer);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) return;  // the daemon exited
        const std::lock_guard lock(drained_mutex_);
        drained_.append(buffer, static_cast<std::size_t>(n));
      }
    });
  }
  [[nodiscard]] bool ok() const { return !input_.empty(); }
  [[nodiscard]] const std::string& input() const { return input_; }
  [[nodiscard]] const std::string& output() const { return output_; }
  [[nodiscard]] const std::string& log() const { return log_; }

 private:
  Finished finish() {
    if (!drain_.joinable()) return wait_child(child_, 10s);
    Finished result;
    result.exit_code = child_.wait_or_kill(10s);
    drain_.join();
    result.err = drained_;
    return result;
  }

  ChildProcess child_;
  std::thread drain_;
  std::mutex drained_mutex_;
  std::string drained_;
  bool stopped_ = false;
  std::string log_;
  std::string input_;
  std::string output_;
};

// ---- sockets -------------------------------------------------------------------------------

struct Keys {
  std::string server_public;
  std::string client_public;
  std::string client_secret;
};

zmq::socket_t make_socket(zmq::context_t& context, zmq::socket_type type,
                          const std::optional<Keys>& keys) {
  zmq::socket_t socket(context, type);
  socket.set(zmq::sockopt::linger, 0);
  // A PUSH whose peer refused its handshake has no pipe until it reconnects: never block.
  socket.set(zmq::sockopt::sndtimeo, 2000);
  if (keys) {
    socket.set(zmq::sockopt::curve_serverkey, keys->server_public);
    socket.set(zmq::sockopt::curve_publickey, keys->client_public);
    socket.set(zmq::sockopt::curve_secretkey, keys->client_secret);
  }
  return socket;
}

void send(zmq::socket_t& push, const protocol::Message& message) {
  std::vector<std::byte> bytes;
  ASSERT_TRUE(protocol::encode(message, bytes).ok());
  push.send(zmq::const_buffer(bytes.data(), bytes.size()), zmq::send_flags::none);
}

struct Got {
  std::string topic;
  protocol::Message message;
};

std::optional<Got> receive(zmq::socket_t& sub, std::chrono::milliseconds timeout) {
  const auto deadline = SteadyClock::now() + timeout;
  while (SteadyClock::now() < deadline) {
    zmq_pollitem_t item{sub.handle(), 0, ZMQ_POLLIN, 0};
    zmq::poll(&item, 1, 20ms);
    if ((item.revents & ZMQ_POLLIN) == 0) continue;
    zmq::message_t topic;
    zmq::message_t payload;
    (void)sub.recv(topic);
    if (!topic.more()) continue;
    (void)sub.recv(payload);
    const protocol::DecodeResult<protocol::Message> decoded = protocol::decode(
        std::span<const std::byte>(static_cast<const std::byte*>(payload.data()), payload.size()));
    if (!decoded) continue;
    return Got{topic.to_string(), *decoded};
  }
  return std::nullopt;
}

// The $daemon/status details answering a Control status request sent now (after everything
// sent before it on `push`: one pipe keeps its order); `controls_sent` counts our requests.
std::optional<nlohmann::json> daemon_status(zmq::socket_t& push, zmq::socket_t& sub,
                                            std::uint64_t& controls_sent) {
  protocol::ControlMessage control;
  control.request = protocol::ControlRequest::status;
  send(push, control);
  ++controls_sent;
  const auto deadline = SteadyClock::now() + 5s;
  while (SteadyClock::now() < deadline) {
    std::optional<Got> got = receive(sub, 1s);
    if (!got || got->topic != protocol::daemon_status_topic) continue;
    const nlohmann::json& details = std::get<protocol::StatusMessage>(got->message).details;
    if (details.value("controls", std::uint64_t{0}) >= controls_sent) return details;
  }
  return std::nullopt;
}

protocol::MetadataMessage metadata(const std::string& stream, std::size_t markers,
                                   double rate_hz = 100.0) {
  protocol::MetadataMessage m;
  m.stream = stream;
  m.metadata_version = 1;
  m.rate_hz = rate_hz;
  for (std::size_t k = 0; k < markers; ++k) {
    std::string name = std::to_string(k);
    name.insert(name.begin(), 'M');  // (not "M" + …: a GCC 12 -Wrestrict false positive)
    m.marker_names.push_back(std::move(name));
  }
  return m;
}

// A smooth synthetic frame: marker k at (100 k + 50 sin(t/10), 20 cos(t/7), 1000 + k).
protocol::FrameMessage frame(const std::string& stream, std::size_t markers, std::uint64_t sequence,
                             double t) {
  protocol::FrameMessage f;
  f.stream = stream;
  f.sequence = sequence;
  f.source_frame = static_cast<std::int64_t>(t);
  f.metadata_version = 1;
  for (std::size_t k = 0; k < markers; ++k) {
    const double kk = static_cast<double>(k);
    f.positions_mm.push_back(100.0 * kk + 50.0 * std::sin(t / 10.0 + kk));
    f.positions_mm.push_back(20.0 * std::cos(t / 7.0 + kk) + 10.0 * kk);
    f.positions_mm.push_back(1000.0 + 30.0 * std::sin(t / 13.0 + 2.0 * kk));
    f.states.push_back(protocol::MarkerState::observed);
  }
  return f;
}

// The stream's last status details before its end-of-stream (all frames then out).
struct StreamRun {
  std::size_t live = 0;
  std::size_t smoothed = 0;
  std::vector<protocol::FrameMessage> live_frames;
  std::optional<nlohmann::json> details;
  bool eos = false;
};

StreamRun collect(zmq::socket_t& sub, const std::string& stream, std::chrono::seconds total) {
  StreamRun run;
  const auto deadline = SteadyClock::now() + total;
  while (SteadyClock::now() < deadline) {
    std::optional<Got> got = receive(sub, 500ms);
    if (!got) {
      if (run.eos) break;
      continue;
    }
    if (got->topic == protocol::topic(stream, protocol::TopicKind::live)) {
      ++run.live;
      run.live_frames.push_back(std::get<protocol::FrameMessage>(got->message));
    } else if (got->topic == protocol::topic(stream, protocol::TopicKind::smoothed)) {
      ++run.smoothed;
    } else if (got->topic == protocol::topic(stream, protocol::TopicKind::status)) {
      run.details = std::get<protocol::StatusMessage>(got->message).details;
      if (run.eos) break;  // the status published right after the end-of-stream
    } else if (got->topic == protocol::topic(stream, protocol::TopicKind::eos)) {
      run.eos = true;
    }
  }
  return run;
}

struct Session {
  zmq::context_t context;
  std::uint64_t controls_sent = 0;
  zmq::socket_t push;
  zmq::socket_t sub;
  Session(const Daemon& daemon, const std::vector<std::string>& prefixes,
          const std::optional<Keys>& keys = std::nullopt)
      : push(make_socket(context, zmq::socket_type::push, keys)),
        sub(make_socket(context, zmq::socket_type::sub, keys)) {
    sub.connect(daemon.output());
    sub.set(zmq::sockopt::subscribe, std::string(protocol::daemon_status_topic));
    for (const std::string& p : prefixes) sub.set(zmq::sockopt::subscribe, p);
    push.connect(daemon.input());
  }
  // True once the daemon answered our $daemon/status subscription.
  bool connected() {
    const auto deadline = SteadyClock::now() + 5s;
    while (SteadyClock::now() < deadline) {
      std::optional<Got> got = receive(sub, 500ms);
      if (got && got->topic == protocol::daemon_status_topic) return true;
    }
    return false;
  }
};

std::uint64_t count(const std::optional<nlohmann::json>& details, const char* group,
                    const char* key) {
  if (!details || !details->contains(group) || !(*details)[group].contains(key)) return 0;
  return (*details)[group][key].get<std::uint64_t>();
}

fs::path scratch_dir(const std::string& name) {
  const fs::path dir =
      fs::temp_directory_path() / ("markerfill_faults_" + std::to_string(getpid()) + "_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::string read_text(const fs::path& path) {
  std::ifstream in(path);
  std::string line;
  std::string key;
  while (std::getline(in, line)) {
    if (!line.empty() && line[0] != '#') key = line;
  }
  return key;
}

// ---- 1. CURVE --------------------------------------------------------------------------------

struct CurveSetup {
  fs::path dir;
  Keys alice;
  Keys bob;
  Keys stranger;
};

std::optional<CurveSetup> make_keys(const std::string& name) {
  CurveSetup setup;
  setup.dir = scratch_dir(name);
  for (const char* who : {"server", "alice", "bob", "stranger"}) {
    const Finished keygen = run(MARKERFILL_PATH, {"keygen", (setup.dir / who).string()});
    EXPECT_EQ(keygen.exit_code, 0) << keygen.err;
    if (keygen.exit_code != 0) return std::nullopt;
  }
  struct stat info = {};
  EXPECT_EQ(stat((setup.dir / "server.key").c_str(), &info), 0);
  EXPECT_EQ(info.st_mode & 0777, 0600U) << "secret key file mode";
  {
    std::ofstream allow(setup.dir / "allow");
    allow << "# authorised producers and subscribers\n"
          << read_text(setup.dir / "alice.pub") << "\n"
          << read_text(setup.dir / "bob.pub") << "\n";
  }
  const std::string server_public = read_text(setup.dir / "server.pub");
  auto keys_of = [&](const char* who) {
    return Keys{server_public, read_text(setup.dir / (std::string(who) + ".pub")),
                read_text(setup.dir / (std::string(who) + ".key"))};
  };
  setup.alice = keys_of("alice");
  setup.bob = keys_of("bob");
  setup.stranger = keys_of("stranger");
  return setup;
}

TEST(Faults, CurveAdmitsOnlyAllowedKeysAndCountsFailures) {
  if (!keys::curve_available()) GTEST_SKIP() << "libzmq without CURVE";
  const std::optional<CurveSetup> keys = make_keys("curve");
  ASSERT_TRUE(keys);
  Daemon daemon({"--curve-key", (keys->dir / "server.key").string(), "--curve-allow",
                 (keys->dir / "allow").string()});
  ASSERT_TRUE(daemon.ok()) << daemon.log();

  // Plain-text and unknown-key subscribers get nothing, not even the daemon status.
  Session plain(daemon, {""});
  Session stranger(daemon, {""}, keys->stranger);
  // The authorised producer streams; both intruders listen the whole time.
  Session alice(daemon, {"cam/"}, keys->alice);
  ASSERT_TRUE(alice.connected());
  send(alice.push, metadata("cam", 5));
  for (std::uint64_t s = 0; s < 100; ++s)
    send(alice.push, frame("cam", 5, s, static_cast<double>(s)));
  protocol::EndOfStreamMessage eos;
  eos.stream = "cam";
  eos.frame_count = 100;
  send(alice.push, eos);
  const StreamRun got = collect(alice.sub, "cam", 20s);
  EXPECT_EQ(got.live, 100U);
  EXPECT_EQ(got.smoothed, 100U);
  EXPECT_FALSE(receive(plain.sub, 300ms)) << "plain-text subscriber received data";
  EXPECT_FALSE(receive(stranger.sub, 300ms)) << "unknown-key subscriber received data";
  // A stranger's frames never reach a stream either.
  send(stranger.push, metadata("evil", 3));

  const std::optional<nlohmann::json> status =
      daemon_status(alice.push, alice.sub, alice.controls_sent);
  ASSERT_TRUE(status);
  EXPECT_TRUE((*status)["auth"]["curve"].get<bool>());
  EXPECT_GE((*status)["auth"]["denied"].get<std::uint64_t>(), 2U);  // stranger push + sub
  EXPECT_GE((*status)["auth"]["handshake_failures"].get<std::uint64_t>(), 1U);  // plain
  EXPECT_EQ((*status)["streams"].size(), 0U) << "evil stream opened";
  const Finished stopped = daemon.stop();
  EXPECT_EQ(stopped.exit_code, 0);
  EXPECT_NE(stopped.err.find("denied"), std::string::npos);
  fs::remove_all(keys->dir);
}

TEST(Faults, CurveClientsReplayAndRecordWithKeys) {
  if (!keys::curve_available()) GTEST_SKIP() << "libzmq without CURVE";
  const std::optional<CurveSetup> keys = make_keys("curve_cli");
  ASSERT_TRUE(keys);
  Daemon daemon({"--curve-key", (keys->dir / "server.key").string(), "--curve-allow",
                 (keys->dir / "allow").string()});
  ASSERT_TRUE(daemon.ok()) << daemon.log();
  const std::string pub = (keys->dir / "server.pub").string();
  const fs::path out = keys->dir / "out.csv";
  ChildProcess record =
      spawn(MARKERFILL_PATH,
            {"record", "--from", daemon.output(), "--stream", "serve", "--out", out.string(),
             "--curve-server", pub, "--curve-key", (keys->dir / "bob.key").string(), "-q"});
  std::this_thread::sleep_for(500ms);  // the recorder subscribes first
  const Finished replay =
      run(MARKERFILL_PATH, {"replay", std::string(MARKERFILL_TEST_DATA_DIR) + "/" + tennis, "--to",
                            daemon.input(), "--status-from", daemon.output(), "--stream", "serve",
                            // a slow (sanitized) daemon may need long for the backlog
                            "--rate", "max", "--timeout-ms", "60000", "--curve-server", pub,
                            "--curve-key", (keys->dir / "alice.key").string(), "-q"});
  EXPECT_EQ(replay.exit_code, 0) << replay.err;
  const Finished recorded = wait_child(record, 30s);
  EXPECT_EQ(recorded.exit_code, 0) << recorded.err;
  EXPECT_GT(fs::exists(out) ? fs::file_size(out) : 0, 1000U);
  // Without keys the replay cannot get through: it times out, exit 1.
  const Finished plain =
      run(MARKERFILL_PATH, {"replay", std::string(MARKERFILL_TEST_DATA_DIR) + "/" + tennis, "--to",
                            daemon.input(), "--rate", "max", "--timeout-ms", "1000", "-q"});
  EXPECT_EQ(plain.exit_code, 1) << plain.err;
  fs::remove_all(keys->dir);
}

TEST(Faults, AnotherPeerCannotFeedResetOrEndAStream) {
  if (!keys::curve_available()) GTEST_SKIP() << "libzmq without CURVE";
  const std::optional<CurveSetup> keys = make_keys("owner");
  ASSERT_TRUE(keys);
  Daemon daemon({"--curve-key", (keys->dir / "server.key").string(), "--curve-allow",
                 (keys->dir / "allow").string()});
  ASSERT_TRUE(daemon.ok()) << daemon.log();
  Session alice(daemon, {"cam/"}, keys->alice);
  Session bob(daemon, {}, keys->bob);
  ASSERT_TRUE(alice.connected());
  ASSERT_TRUE(bob.connected());
  send(alice.push, metadata("cam", 4));
  for (std::uint64_t s = 0; s < 50; ++s)
    send(alice.push, frame("cam", 4, s, static_cast<double>(s)));
  std::this_thread::sleep_for(200ms);
  // Bob spoofs frames, resets the model with other metadata, and ends the stream.
  for (std::uint64_t s = 50; s < 60; ++s) send(bob.push, frame("cam", 4, s, 0.0));
  send(bob.push, metadata("cam", 4, 50.0));
  protocol::EndOfStreamMessage eos;
  eos.stream = "cam";
  send(bob.push, eos);
  std::this_thread::sleep_for(200ms);
  for (std::uint64_t s = 50; s < 100; ++s)
    send(alice.push, frame("cam", 4, s, static_cast<double>(s)));
  send(alice.push, eos);
  const StreamRun got = collect(alice.sub, "cam", 20s);
  EXPECT_EQ(got.live, 100U);  // Alice's 100 frames, none of Bob's
  ASSERT_TRUE(got.details);
  EXPECT_EQ((*got.details)["marker_set_changes"], 0);
  EXPECT_EQ((*got.details)["end_of_streams"], 1);
  const std::optional<nlohmann::json> status =
      daemon_status(alice.push, alice.sub, alice.controls_sent);
  ASSERT_TRUE(status);
  EXPECT_EQ(count(status, "rejected", "not_stream_owner"), 12U);
  fs::remove_all(keys->dir);
}

TEST(Faults, NonLoopbackBindNeedsCurveOrInsecure) {
  const Finished refused = run(MARKERFILLD_PATH, {"--input", "tcp://0.0.0.0:*", "--check-config"});
  EXPECT_EQ(refused.exit_code, 2);
  EXPECT_NE(refused.err.find("--insecure"), std::string::npos) << refused.err;
  const Finished allowed =
      run(MARKERFILLD_PATH, {"--input", "tcp://0.0.0.0:*", "--output", "tcp://127.0.0.1:*",
                             "--insecure", "--check-config"});
  EXPECT_EQ(allowed.exit_code, 0) << allowed.err;
}

// ---- 2. sequence policy ------------------------------------------------------------------

TEST(Faults, OneHugeSequenceDoesNotPoisonTheStreamAndReorderIsReordered) {
  Daemon daemon({});
  ASSERT_TRUE(daemon.ok()) << daemon.log();
  Session session(daemon, {"seq/"});
  ASSERT_TRUE(session.connected());
  send(session.push, metadata("seq", 4));
  std::vector<std::uint64_t> order;
  for (std::uint64_t s = 0; s < 100; ++s) order.push_back(s);
  order.push_back(std::uint64_t{1} << 62);  // the poison frame of issue 9
  for (std::uint64_t s = 100; s < 200; ++s) order.push_back(s);
  order.push_back(201);  // a 1-frame reorder
  order.push_back(200);
  for (std::uint64_t s = 202; s < 300; ++s) order.push_back(s);
  double t = 0;
  for (std::uint64_t s : order) send(session.push, frame("seq", 4, s, t++));
  protocol::EndOfStreamMessage eos;
  eos.stream = "seq";
  send(session.push, eos);
  const StreamRun got = collect(session.sub, "seq", 20s);
  ASSERT_TRUE(got.details);
  const nlohmann::json& seq = (*got.details)["sequence"];
  EXPECT_EQ(got.live, order.size() - 1) << seq.dump();  // all but the late frame 200
  EXPECT_EQ(seq["reordered"], 1);
  EXPECT_EQ(seq["duplicates"], 0);
  EXPECT_EQ(seq["frames_lost"], 0);
  EXPECT_EQ(seq["restarts"], 1);  // the stray 2^62; frame 100 resumed the run before it
}

// ---- 3. lifecycle and budgets --------------------------------------------------------------

TEST(Faults, SlotsAreFreedAtEndOfStreamAndWhenIdle) {
  Daemon daemon({"--max-streams", "2", "--stream-release-ms", "300"});
  ASSERT_TRUE(daemon.ok()) << daemon.log();
  Session session(daemon, {""});
  ASSERT_TRUE(session.connected());
  for (int i = 0; i < 5; ++i) {  // five streams one after the other, each ended
    const std::string name = "s" + std::to_string(i);
    send(session.push, metadata(name, 3));
    for (std::uint64_t s = 0; s < 10; ++s)
      send(session.push, frame(name, 3, s, static_cast<double>(s)));
    protocol::EndOfStreamMessage eos;
    eos.stream = name;
    send(session.push, eos);
  }
  // An ended stream takes new frames only after new metadata; it is listed as ended meanwhile.
  send(session.push, frame("s4", 3, 10, 10.0));
  const std::optional<nlohmann::json> after_end =
      daemon_status(session.push, session.sub, session.controls_sent);
  ASSERT_TRUE(after_end);
  EXPECT_EQ(count(after_end, "rejected", "stream_ended"), 1U) << after_end->dump();
  EXPECT_EQ((*after_end)["streams"].size(), 0U) << after_end->dump();
  EXPECT_FALSE((*after_end)["ended_streams"].empty()) << after_end->dump();
  // Two streams left open (no end): released after 300 ms idle.
  send(session.push, metadata("open1", 3));
  send(session.push, metadata("open2", 3));
  std::this_thread::sleep_for(1200ms);
  send(session.push, metadata("late", 3));  // the status request below follows it at once
  const std::optional<nlohmann::json> status =
      daemon_status(session.push, session.sub, session.controls_sent);
  ASSERT_TRUE(status);
  EXPECT_EQ(count(status, "rejected", "too_many_streams"), 0U) << status->dump();
  EXPECT_EQ((*status)["streams"], nlohmann::json::array({"late"}));
}

TEST(Faults, BudgetsPerPeerMemoryAndMetadataSize) {
  Daemon daemon({"--max-streams-per-peer", "2", "--max-metadata-bytes", "2048",
                 "--memory-budget-bytes", "60000000"});
  ASSERT_TRUE(daemon.ok()) << daemon.log();
  Session session(daemon, {""});
  ASSERT_TRUE(session.connected());
  send(session.push, metadata("a", 3));
  send(session.push, metadata("b", 3));
  send(session.push, metadata("c", 3));      // third stream of this peer
  send(session.push, metadata("big", 500));  // > 2048 bytes of names
  const std::optional<nlohmann::json> first =
      daemon_status(session.push, session.sub, session.controls_sent);
  ASSERT_TRUE(first);
  EXPECT_EQ(count(first, "rejected", "too_many_streams_per_peer"), 1U) << first->dump();
  EXPECT_EQ(count(first, "rejected", "metadata_too_large"), 1U);
  // 500 markers: ~72 MB estimated, above the 60 MB budget.
  Daemon roomy({"--max-metadata-bytes", "1000000", "--memory-budget-bytes", "60000000"});
  ASSERT_TRUE(roomy.ok());
  Session other(roomy, {""});
  ASSERT_TRUE(other.connected());
  protocol::MetadataMessage huge = metadata("huge", 500);
  send(other.push, huge);
  const std::optional<nlohmann::json> second =
      daemon_status(other.push, other.sub, other.controls_sent);
  ASSERT_TRUE(second);
  EXPECT_EQ(count(second, "rejected", "memory_budget"), 1U) << second->dump();
  EXPECT_EQ((*second)["streams"].size(), 0U);
}

TEST(Faults, ReplayReportsTheDaemonsRejectionAndExitsNonZero) {
  const fs::path dir = scratch_dir("reject");
  {
    std::ofstream config(dir / "d.json");
    config << R"({"max_rate_hz": 40})";  // the recording is 50 Hz
  }
  Daemon daemon({"--config", (dir / "d.json").string()});
  ASSERT_TRUE(daemon.ok()) << daemon.log();
  const Finished replay =
      run(MARKERFILL_PATH, {"replay", std::string(MARKERFILL_TEST_DATA_DIR) + "/" + tennis, "--to",
                            daemon.input(), "--status-from", daemon.output(), "--rate", "max"});
  EXPECT_EQ(replay.exit_code, 1) << replay.err;
  EXPECT_NE(replay.err.find("rate_too_high"), std::string::npos) << replay.err;
  // Memory budget: the same, reason memory_budget.
  Daemon tight({"--memory-budget-bytes", "1000000"});
  ASSERT_TRUE(tight.ok());
  const Finished budget =
      run(MARKERFILL_PATH, {"replay", std::string(MARKERFILL_TEST_DATA_DIR) + "/" + tennis, "--to",
                            tight.input(), "--status-from", tight.output(), "--rate", "max"});
  EXPECT_EQ(budget.exit_code, 1) << budget.err;
  EXPECT_NE(budget.err.find("memory_budget"), std::string::npos) << budget.err;
  fs::remove_all(dir);
}

// The frame rejection notices on <stream>/status received within `total` (issue 19 §5).
// The rejection notices on <stream>/status within `total`: frame rejections (with
// rejected_count) and, into `metadata_notices` when given, metadata rejections.
std::vector<nlohmann::json> frame_rejections(
    zmq::socket_t& sub, const std::string& stream, std::chrono::milliseconds total,
    std::vector<nlohmann::json>* metadata_notices = nullptr) {
  std::vector<nlohmann::json> notices;
  const auto deadline = SteadyClock::now() + total;
  while (SteadyClock::now() < deadline) {
    std::optional<Got> got = receive(sub, 100ms);
    if (!got || got->topic != protocol::topic(stream, protocol::TopicKind::status)) continue;
    const nlohmann::json& details = std::get<protocol::StatusMessage>(got->message).details;
    if (!details.contains("rejected")) continue;
    if (details.contains("rejected_count")) {
      notices.push_back(details);
    } else if (metadata_notices != nullptr) {
      metadata_notices->push_back(details);
    }
  }
  return notices;
}

// A producer whose frames the daemon refuses learns it: the input is PULL, so the daemon says
// so on <stream>/status, and replay stops at once, naming the reason, exit 1.
TEST(Faults, ReplayWhoseFramesAreRejectedExitsNonZeroNamingTheReason) {
  Daemon daemon({});
  ASSERT_TRUE(daemon.ok()) << daemon.log();
  Session watcher(daemon, {"ended/status"});
  ASSERT_TRUE(watcher.connected());
  // 1 092 frames at 100 Hz: about 11 s, so the end below lands mid-stream.
  ChildProcess replay = spawn(
      MARKERFILL_PATH, {"replay", std::string(MARKERFILL_TEST_DATA_DIR) + "/" + tennis, "--to",
                        daemon.input(), "--status-from", daemon.output(), "--stream", "ended",
                        "--rate", "100", "--metadata-period", "60", "--timeout-ms", "10000"});
  std::this_thread::sleep_for(1500ms);
  // Another producer of this host (the same peer on loopback) ends the stream: the replay's
  // next frames are rejected stream_ended.
  protocol::EndOfStreamMessage eos;
  eos.stream = "ended";
  send(watcher.push, eos);
  const auto sent_end = SteadyClock::now();
  const Finished replayed = wait_child(replay, 30s);
  EXPECT_LT(SteadyClock::now() - sent_end, 5s) << "replay did not stop at once";
  EXPECT_EQ(replayed.exit_code, 1) << replayed.err;
  EXPECT_NE(replayed.err.find("stream_ended"), std::string::npos) << replayed.err;
  EXPECT_NE(replayed.err.find("rejected"), std::string::npos) << replayed.err;

  const std::vector<nlohmann::json> notices = frame_rejections(watcher.sub, "ended", 1s);
  ASSERT_FALSE(notices.empty());
  const nlohmann::json& first = notices.front();
  EXPECT_EQ(first["rejected"], "stream_ended") << first.dump();
  EXPECT_EQ(first["message_type"], "frame") << first.dump();
  EXPECT_GE(first["rejected_count"].get<std::uint64_t>(), 1U) << first.dump();
  EXPECT_FALSE(first["peer"].get<std::string>().empty()) << first.dump();
  EXPECT_GT(first["frame"]["sequence"].get<std::uint64_t>(), 0U) << first.dump();
  EXPECT_GT(first["frame"]["capture_time_ns"].get<std::int64_t>(), 0) << first.dump();
  const std::optional<nlohmann::json> status =
      daemon_status(watcher.push, watcher.sub, watcher.controls_sent);
  ASSERT_TRUE(status);
  EXPECT_GE(count(status, "rejected", "stream_ended"),
            notices.back()["rejected_count"].get<std::uint64_t>());
}

// Frames of another peer on a stream are rejected not_stream_owner and told to that peer; the
// owner's replay sees the notice, knows the frames are not its own, and finishes with exit 0.
// ... nor does another peer's refused Metadata on the stream name (the notice names it).
TEST(Faults, AnotherPeersRejectedFramesDoNotStopTheOwnersReplay) {
  if (!keys::curve_available()) GTEST_SKIP() << "libzmq without CURVE";
  const std::optional<CurveSetup> keys = make_keys("intruder");
  ASSERT_TRUE(keys);
  Daemon daemon({"--curve-key", (keys->dir / "server.key").string(), "--curve-allow",
                 (keys->dir / "allow").string()});
  ASSERT_TRUE(daemon.ok()) << daemon.log();
  const std::string pub = (keys->dir / "server.pub").string();
  Session bob(daemon, {"owned/status"}, keys->bob);
  ASSERT_TRUE(bob.connected());
  ChildProcess replay =
      spawn(MARKERFILL_PATH, {"replay", std::string(MARKERFILL_TEST_DATA_DIR) + "/" + tennis,
                              "--to", daemon.input(), "--status-from", daemon.output(), "--stream",
                              "owned", "--rate", "200", "--timeout-ms", "20000", "--curve-server",
                              pub, "--curve-key", (keys->dir / "alice.key").string(), "-q"});
  std::this_thread::sleep_for(1500ms);
  protocol::MetadataMessage intruding = metadata("owned", 4);
  intruding.source = "intruder";
  send(bob.push, intruding);
  for (std::uint64_t s = 0; s < 20; ++s) {
    protocol::FrameMessage f = frame("owned", 4, 100 + s, static_cast<double>(s));
    f.capture_time_ns = 1;
    send(bob.push, f);
  }
  std::vector<nlohmann::json> refused_metadata;
  const std::vector<nlohmann::json> notices =
      frame_rejections(bob.sub, "owned", 1s, &refused_metadata);
  const Finished replayed = wait_child(replay, 60s);
  EXPECT_EQ(replayed.exit_code, 0) << replayed.err;
  ASSERT_EQ(refused_metadata.size(), 1u);
  EXPECT_EQ(refused_metadata.front()["rejected"], "not_stream_owner");
  EXPECT_EQ(refused_metadata.front()["metadata"]["source"], "intruder");
  ASSERT_FALSE(notices.empty());
  EXPECT_EQ(notices.front()["rejected"], "not_stream_owner") << notices.front().dump();
  EXPECT_EQ(notices.front()["peer"], keys->bob.client_public) << notices.front().dump();
  EXPECT_EQ(notices.back()["frame"]["capture_time_ns"], 1) << notices.back().dump();
  fs::remove_all(keys->dir);
}

// ---- 3a. stream openings do not stall other streams (issue 19 §1) ----------------------------

// Capture → receipt latency (ns) and count of a victim stream's live frames.
struct VictimRun {
  std::vector<std::int64_t> latency_ns;
  std::vector<std::uint64_t> sequences;
};

std::int64_t quantile(std::vector<std::int64_t> values, double q) {
  if (values.empty()) return 0;
  std::sort(values.begin(), values.end());
  const auto i = static_cast<std::size_t>(q * static_cast<double>(values.size() - 1));
  return values[i];
}

// A victim stream (10 markers, 200 Hz realtime, capture time stamped at send) runs while
// another producer opens and ends `streams` streams of 512 markers, `rounds` times (metadata and
// end of stream at once: the slots come back at once). The builds run off the socket thread:
// the victim keeps its latency and loses nothing; each opening is counted in the status.
// MARKERFILL_OPENING_STREAMS=63 runs the issue's scenario (about 3 GB of filler builds).
TEST(Faults, OpeningLargeStreamsDoesNotStallAnotherStream) {
#if defined(MARKERFILL_SANITIZED)
  std::size_t streams = 4;  // each build is many times slower under a sanitizer
#else
  std::size_t streams = 16;
#endif
  if (const char* env = std::getenv("MARKERFILL_OPENING_STREAMS")) {
    streams = static_cast<std::size_t>(std::max(1L, std::atol(env)));
  }
  const int rounds = 2;
  Daemon daemon({"--max-stream-opens-per-s", "0", "--max-streams-per-peer", "1000"});
  ASSERT_TRUE(daemon.ok()) << daemon.log();
  daemon.drain_log();  // the lines of 60+ openings
  Session victim(daemon, {"victim/live"});
  ASSERT_TRUE(victim.connected());
  send(victim.push, metadata("victim", 10, 200.0));

  constexpr std::uint64_t victim_frames = 1000;  // 5 s at 200 Hz
  std::thread hog([&] {
    zmq::context_t context;
    zmq::socket_t push = make_socket(context, zmq::socket_type::push, std::nullopt);
    push.set(zmq::sockopt::sndtimeo, 10000);
    push.set(zmq::sockopt::linger, 10000);  // what is still queued leaves before the close
    push.connect(daemon.input());
    std::this_thread::sleep_for(500ms);  // the victim is flowing first
    for (int round = 0; round < rounds; ++round) {
      for (std::size_t i = 0; i < streams; ++i) {
        const std::string name = "hog" + std::to_string(i);
        send(push, metadata(name, 512, 100.0));
        protocol::EndOfStreamMessage eos;
        eos.stream = name;
        send(push, eos);
      }
    }
  });

  // The receiver has the SUB socket to itself until it is joined.
  VictimRun run;
  std::thread receiver([&] {
    const auto deadline = SteadyClock::now() + 60s;
    while (run.sequences.size() < victim_frames && SteadyClock::now() < deadline) {
      zmq_pollitem_t item{victim.sub.handle(), 0, ZMQ_POLLIN, 0};
      zmq::poll(&item, 1, 100ms);
      if ((item.revents & ZMQ_POLLIN) == 0) continue;
      zmq::message_t topic;
      zmq::message_t payload;
      (void)victim.sub.recv(topic);
      if (!topic.more()) continue;
      (void)victim.sub.recv(payload);
      const std::int64_t now_ns = wall_time_ns();
      if (topic.to_string_view() != "victim/live") continue;
      const protocol::DecodeResult<protocol::Message> decoded =
          protocol::decode(std::span<const std::byte>(static_cast<const std::byte*>(payload.data()),
                                                      payload.size()));
      if (!decoded) continue;
      const auto& f = std::get<protocol::FrameMessage>(*decoded);
      run.latency_ns.push_back(now_ns - f.capture_time_ns);
      run.sequences.push_back(f.sequence);
    }
  });
  const SteadyClock::time_point start = SteadyClock::now();
  for (std::uint64_t s = 0; s < victim_frames; ++s) {
    std::this_thread::sleep_until(start + std::chrono::microseconds(5000 * s));
    protocol::FrameMessage f = frame("victim", 10, s, static_cast<double>(s));
    f.capture_time_ns = wall_time_ns();
    send(victim.push, f);
  }
  hog.join();
  receiver.join();

  // Every victim frame, in order.
  if (run.sequences.size() != victim_frames) {
    const std::optional<nlohmann::json> status =
        daemon_status(victim.push, victim.sub, victim.controls_sent);
    ADD_FAILURE() << (status ? status->dump() : "no status");
    const Finished stopped = daemon.stop();
    ADD_FAILURE() << "daemon exit " << stopped.exit_code << ": "
                  << stopped.err.substr(stopped.err.size() > 4000 ? stopped.err.size() - 4000 : 0);
  }
  ASSERT_EQ(run.sequences.size(), victim_frames);
  for (std::uint64_t s = 0; s < victim_frames; ++s) ASSERT_EQ(run.sequences[s], s);
  const std::int64_t p50 = quantile(run.latency_ns, 0.5);
  const std::int64_t p99 = quantile(run.latency_ns, 0.99);
  const std::int64_t max = quantile(run.latency_ns, 1.0);
  std::printf(
      "victim capture->receipt over %zu frames, %d x %zu openings of 512 markers: "
      "p50 %.2f ms, p99 %.2f ms, max %.2f ms\n",
      run.latency_ns.size(), rounds, streams, static_cast<double>(p50) / 1e6,
      static_cast<double>(p99) / 1e6, static_cast<double>(max) / 1e6);
  // Generous (a loaded 2-core machine): built on the socket thread it was seconds.
  EXPECT_LT(p99, 1'000'000'000) << "victim p99 " << p99 << " ns";

  // Every opening counted and built; nothing refused.
  std::optional<nlohmann::json> status;
  const auto built_deadline = SteadyClock::now() + 90s;
  const std::uint64_t openings = 1 + static_cast<std::uint64_t>(rounds) * streams;
  while (SteadyClock::now() < built_deadline) {
    status = daemon_status(victim.push, victim.sub, victim.controls_sent);
    if (status && (*status)["openings"]["built"].get<std::uint64_t>() >= openings) break;
    std::this_thread::sleep_for(200ms);
  }
  ASSERT_TRUE(status);
  const nlohmann::json& o = (*status)["openings"];
  std::printf("openings: %s\n", o.dump().c_str());
  EXPECT_EQ(o["requested"], openings) << status->dump();
  EXPECT_EQ(o["built"], openings) << o.dump();
  EXPECT_EQ(o["building"], 0) << o.dump();
  EXPECT_EQ(o["queue_full"], 0) << o.dump();
  EXPECT_GE(o["queued"].get<std::uint64_t>(), 1U) << "the hogs' end of stream waits for the build";
  EXPECT_EQ(count(status, "rejected", "stream_ended"), 0U) << status->dump();
  EXPECT_EQ(count(status, "rejected", "unknown_stream"), 0U) << status->dump();
}

// Frames that arrive while their stream is built are held, in order, and all processed once it
// is ready; openings above the per-peer rate are refused (told on <stream>/status, counted).
TEST(Faults, FramesQueuedDuringAnOpeningAreAllProcessedAndOpeningsAreRateLimited) {
  // One opening in a burst, the next after 1000 s: "big" takes it.
  Daemon daemon({"--max-stream-opens-per-s", "0.001"});
  ASSERT_TRUE(daemon.ok()) << daemon.log();
  Session session(daemon, {"big/", "r"});
  ASSERT_TRUE(session.connected());
  send(session.push, metadata("big", 300, 100.0));  // frames follow at once, before it is built
  for (std::uint64_t s = 0; s < 200; ++s) {
    send(session.push, frame("big", 300, s, static_cast<double>(s)));
  }
  protocol::EndOfStreamMessage eos;
  eos.stream = "big";
  send(session.push, eos);
  const StreamRun got = collect(session.sub, "big", 30s);
  ASSERT_EQ(got.live_frames.size(), 200U);
  for (std::uint64_t s = 0; s < 200; ++s) {
    EXPECT_EQ(got.live_frames[s].source_frame, static_cast<std::int64_t>(s));
  }
  EXPECT_TRUE(got.eos);
  for (int i = 0; i < 5; ++i) send(session.push, metadata("r" + std::to_string(i), 3));
  std::size_t notices = 0;
  const auto deadline = SteadyClock::now() + 5s;
  while (notices < 5 && SteadyClock::now() < deadline) {
    const std::optional<Got> notice = receive(session.sub, 500ms);
    if (!notice || !notice->topic.starts_with("r")) continue;
    if (const auto* st = std::get_if<protocol::StatusMessage>(&notice->message);
        st != nullptr && st->details.value("rejected", "") == "stream_open_rate") {
      ++notices;
    }
  }
  EXPECT_EQ(notices, 5U);
  const std::optional<nlohmann::json> status =
      daemon_status(session.push, session.sub, session.controls_sent);
  ASSERT_TRUE(status);
  EXPECT_EQ(count(status, "rejected", "stream_open_rate"), 5U) << status->dump();
  EXPECT_EQ((*status)["openings"]["rate_limited"], 5) << status->dump();
  EXPECT_EQ((*status)["openings"]["requested"], 1) << status->dump();
  EXPECT_EQ((*status)["openings"]["built"], 1) << status->dump();
  EXPECT_GE((*status)["openings"]["queued"].get<std::uint64_t>(), 1U) << status->dump();
}

// ---- 3b. a daemon restart mid-stream (issue 19 §2) -------------------------------------------

// The frames `markerfill record` reported lost in its summary line ("…, N lost, …").
std::optional<std::uint64_t> reported_lost(const std::string& err) {
  const std::size_t at = err.find(" lost, ");
  if (at == std::string::npos) return std::nullopt;
  std::size_t begin = at;
  while (begin > 0 && std::isdigit(static_cast<unsigned char>(err[begin - 1])) != 0) --begin;
  if (begin == at) return std::nullopt;
  return std::stoull(err.substr(begin, at - begin));
}

// kill -9 of markerfilld while `replay` feeds it and two recorders record, and a new daemon on
// the same ports 1 s later: the new session starts at sequence 0, which must not read as
// "0 lost". Both recorders count the frames the restart cost and name the session change;
// the strict one exits 3, the one with --allow-loss 0; replay exits 3 saying the daemon
// restarted.
TEST(Faults, DaemonRestartMidStreamIsCountedAndReportedByRecordAndReplay) {
  const fs::path dir = scratch_dir("restart");
  auto first = std::make_unique<Daemon>(std::vector<std::string>{});
  ASSERT_TRUE(first->ok()) << first->log();
  const std::string input = first->input();
  const std::string output = first->output();
  const std::string file = std::string(MARKERFILL_TEST_DATA_DIR) + "/" + tennis;
  ChildProcess strict =
      spawn(MARKERFILL_PATH, {"record", "--from", output, "--stream", "restart", "--out",
                              (dir / "strict.csv").string(), "--timeout-ms", "20000"});
  ChildProcess tolerant =
      spawn(MARKERFILL_PATH,
            {"record", "--from", output, "--stream", "restart", "--topic", "smoothed", "--out",
             (dir / "tolerant.csv").string(), "--timeout-ms", "20000", "--allow-loss"});
  std::this_thread::sleep_for(1s);  // the subscriptions reach the daemon (slow joiner)
  // 1 092 frames at 100 Hz: the kill lands mid-stream (also at sanitizer speed).
  ChildProcess replay =
      spawn(MARKERFILL_PATH, {"replay", file, "--to", input, "--status-from", output, "--stream",
                              "restart", "--rate", "100", "--timeout-ms", "10000"});
  std::this_thread::sleep_for(1500ms);
  (void)first->kill9();
  first.reset();
  std::this_thread::sleep_for(1s);
  Daemon second({}, input, output);
  ASSERT_TRUE(second.ok()) << second.log();

  const Finished replayed = wait_child(replay, 60s);
  const Finished strict_run = wait_child(strict, 60s);
  const Finished tolerant_run = wait_child(tolerant, 60s);
  EXPECT_EQ(replayed.exit_code, 3) << replayed.err;
  EXPECT_NE(replayed.err.find("restarted"), std::string::npos) << replayed.err;

  EXPECT_EQ(strict_run.exit_code, 3) << strict_run.err;
  EXPECT_NE(strict_run.err.find("the daemon restarted during the recording"), std::string::npos)
      << strict_run.err;
  EXPECT_NE(strict_run.err.find("daemon session changed 1 time"), std::string::npos)
      << strict_run.err;
  const std::optional<std::uint64_t> strict_lost = reported_lost(strict_run.err);
  ASSERT_TRUE(strict_lost) << strict_run.err;
  EXPECT_GT(*strict_lost, 0U) << strict_run.err;

  EXPECT_EQ(tolerant_run.exit_code, 0) << tolerant_run.err;
  EXPECT_NE(tolerant_run.err.find("daemon session changed 1 time"), std::string::npos)
      << tolerant_run.err;
  const std::optional<std::uint64_t> tolerant_lost = reported_lost(tolerant_run.err);
  ASSERT_TRUE(tolerant_lost) << tolerant_run.err;
  EXPECT_GT(*tolerant_lost, 0U) << tolerant_run.err;
  fs::remove_all(dir);
}

// ---- 3c. SIGTERM during a fit (issue 19 §7) ---------------------------------------------------

// SIGTERM while the first model of a 512-marker stream is being fitted (an eigen-decomposition
// of 1 536 coordinates, seconds under a sanitizer) and while frames are still queued on the
// input: the fit is cancelled, every frame that reached the daemon is processed and published,
// and the daemon exits within the bound.
TEST(Faults, SigtermDuringA512MarkerFitPublishesEveryQueuedFrameAndExitsPromptly) {
  constexpr std::size_t markers = 512;
  // 150 frames queued at the signal (as in the issue: 145); fewer where each takes longer.
#if defined(MARKERFILL_SANITIZED)
  constexpr std::uint64_t frames = 110;
#else
  constexpr std::uint64_t frames = 210;
#endif
  Daemon daemon({});  // warm-up 30 frames
  ASSERT_TRUE(daemon.ok()) << daemon.log();
  daemon.drain_log();
  Session session(daemon, {"wide/live", "wide/status"});
  session.sub.set(zmq::sockopt::rcvhwm, 0);  // everything published is kept for the count below
  ASSERT_TRUE(session.connected());
  send(session.push, metadata("wide", markers, 100.0));
  constexpr std::uint64_t before_fit = 60;  // the fit starts at frame 29
  for (std::uint64_t s = 0; s < before_fit; ++s) {
    send(session.push, frame("wide", markers, s, static_cast<double>(s)));
  }
  std::vector<std::uint64_t> live;
  std::optional<nlohmann::json> last_status;
  auto take = [&](const Got& got) {
    if (got.topic == "wide/live") {
      live.push_back(std::get<protocol::FrameMessage>(got.message).sequence);
    } else if (got.topic == "wide/status") {
      last_status = std::get<protocol::StatusMessage>(got.message).details;
    }
  };
  const auto started = SteadyClock::now();
  while (live.size() < 40 && SteadyClock::now() - started < 30s) {
    if (std::optional<Got> got = receive(session.sub, 100ms)) take(*got);
  }
  ASSERT_GE(live.size(), 40U) << "the daemon did not start publishing";
  // The rest in a burst: on the daemon's input queue within milliseconds (loopback, 12 kB
  // each), processed in hundreds.
  for (std::uint64_t s = before_fit; s < frames; ++s) {
    send(session.push, frame("wide", markers, s, static_cast<double>(s)));
  }
  std::this_thread::sleep_for(50ms);
  const auto signalled = SteadyClock::now();
  const Finished stopped = daemon.stop();
  const auto exit_ms =
      std::chrono::duration_cast<std::chrono::milliseconds>(SteadyClock::now() - signalled);
  EXPECT_EQ(stopped.exit_code, 0) << stopped.err;
  while (std::optional<Got> got = receive(session.sub, 500ms)) take(*got);
  std::printf("SIGTERM during a %zu-marker fit: exit after %lld ms, %zu of %llu frames out\n",
              markers, static_cast<long long>(exit_ms.count()), live.size(),
              static_cast<unsigned long long>(frames));
  EXPECT_EQ(live.size(), frames) << stopped.err.substr(
      stopped.err.size() > 3000 ? stopped.err.size() - 3000 : 0);
  for (std::size_t i = 0; i < live.size(); ++i) ASSERT_EQ(live[i], i);
    // The README promises under 1 s; the bound leaves room for a loaded machine (uncancelled, the
    // fit alone held the exit for 2.5 s in a Release build, many times that under a sanitizer).
    // Under TSan the process teardown alone took about 1.1 s after the daemon's "stopped".
#if defined(MARKERFILL_SANITIZED)
  constexpr long long exit_bound_ms = 2500;
#else
  constexpr long long exit_bound_ms = 1500;
#endif
  EXPECT_LT(exit_ms.count(), exit_bound_ms) << stopped.err;
  ASSERT_TRUE(last_status) << "no final status";
  EXPECT_EQ((*last_status)["frames_in"], frames) << last_status->dump();
}

// ---- 3d. output-queue budget (issue 19 §4) ----------------------------------------------------

// Two subscribers that stop reading hold the stream's output in their queues; past the total
// budget the one holding the most is cut (counted, logged, in the status), the daemon and a
// subscriber that keeps up go on, losing nothing.
TEST(Faults, StalledSubscribersAreCutPastTheOutputQueueBudget) {
  constexpr std::size_t markers = 100;
  constexpr std::uint64_t frames = 5000;  // about 25 MB of live + smoothed per subscriber
  Daemon daemon({"--output-queue-budget-bytes", "2000000"});  // and no per-subscriber HWM
  ASSERT_TRUE(daemon.ok()) << daemon.log();
  daemon.drain_log();
  Session healthy(daemon, {"q/live", "q/status", "q/eos"});
  healthy.sub.set(zmq::sockopt::rcvhwm, 0);
  ASSERT_TRUE(healthy.connected());
  zmq::context_t context;
  std::vector<zmq::socket_t> stalled;
  for (int i = 0; i < 2; ++i) {
    zmq::socket_t& sub = stalled.emplace_back(context, zmq::socket_type::sub);
    sub.set(zmq::sockopt::linger, 0);
    sub.set(zmq::sockopt::rcvhwm, 1);  // never read: the queue is on the daemon's side
    sub.set(zmq::sockopt::rcvbuf, 4096);
    sub.set(zmq::sockopt::subscribe, "q/");
    sub.connect(daemon.output());
  }
  std::this_thread::sleep_for(500ms);  // their subscriptions reach the daemon
  send(healthy.push, metadata("q", markers, 100.0));
  for (std::uint64_t s = 0; s < frames; ++s) {
    send(healthy.push, frame("q", markers, s, static_cast<double>(s)));
    if (s % 500 == 499) std::this_thread::sleep_for(150ms);  // the budget is checked meanwhile
  }
  protocol::EndOfStreamMessage eos;
  eos.stream = "q";
  send(healthy.push, eos);
  const StreamRun got = collect(healthy.sub, "q", 60s);
  EXPECT_EQ(got.live_frames.size(), frames);
  for (std::size_t i = 0; i < got.live_frames.size(); ++i) {
    ASSERT_EQ(got.live_frames[i].sequence, i);
  }
  const std::optional<nlohmann::json> status =
      daemon_status(healthy.push, healthy.sub, healthy.controls_sent);
  ASSERT_TRUE(status);
  const nlohmann::json& xpub = (*status)["outputs"][0];
  std::printf("output: %s\n", xpub.dump().c_str());
  EXPECT_GE(xpub["subscribers_cut"].get<std::uint64_t>(), 1U) << xpub.dump();
  EXPECT_EQ(xpub["queue_budget_bytes"], 2000000) << xpub.dump();
  const Finished stopped = daemon.stop();
  EXPECT_EQ(stopped.exit_code, 0);
  EXPECT_NE(stopped.err.find("output queue budget"), std::string::npos) << stopped.err;
}

// ---- 4. input plausibility --------------------------------------------------------------------

TEST(Faults, ZeroPositionAndOneMetreJumpAreInputRejected) {
  Daemon daemon({});
  ASSERT_TRUE(daemon.ok()) << daemon.log();
  Session session(daemon, {"p/"});
  ASSERT_TRUE(session.connected());
  send(session.push, metadata("p", 4));
  for (std::uint64_t s = 0; s < 100; ++s) {
    protocol::FrameMessage f = frame("p", 4, s, static_cast<double>(s));
    if (s == 60) {
      f.positions_mm[0] = f.positions_mm[1] = f.positions_mm[2] = 0.0;  // marker 0 at origin
      f.positions_mm[3] += 1000.0;                                      // marker 1 jumps 1 m
    }
    send(session.push, f);
  }
  protocol::EndOfStreamMessage eos;
  eos.stream = "p";
  send(session.push, eos);
  const StreamRun got = collect(session.sub, "p", 20s);
  ASSERT_EQ(got.live_frames.size(), 100U);
  EXPECT_EQ(got.live_frames[60].states[0], protocol::MarkerState::input_rejected);
  EXPECT_EQ(got.live_frames[60].states[1], protocol::MarkerState::input_rejected);
  EXPECT_EQ(got.live_frames[61].states[1], protocol::MarkerState::observed);
  ASSERT_TRUE(got.details);
  EXPECT_EQ((*got.details)["rejected_samples"]["zero_position"], 1);
  EXPECT_EQ((*got.details)["rejected_samples"]["implausible_jump"], 1);
}

// Issue 19 §7: the jump test is a speed over the time since the marker's last accepted position
// that a marker reaches only by accelerating. At 50 Hz a 1 m one-frame jump (which the per-frame
// bound, 50 m/s × 20 ms + 20 mm, let through) and at 100 Hz four 0.5 m steps (which carried a
// marker 2 m in 4 frames) are input_rejected, and the marker is accepted again where it is.
TEST(Faults, JumpsAreJudgedByTheTimeSinceTheLastAcceptedPositionAt50And100Hz) {
  Daemon daemon({});
  ASSERT_TRUE(daemon.ok()) << daemon.log();
  Session s50(daemon, {"j50/"});
  Session s100(daemon, {"j100/"});
  ASSERT_TRUE(s50.connected());
  ASSERT_TRUE(s100.connected());
  send(s50.push, metadata("j50", 4, 50.0));
  send(s100.push, metadata("j100", 4, 100.0));
  for (std::uint64_t s = 0; s < 100; ++s) {
    protocol::FrameMessage f50 = frame("j50", 4, s, static_cast<double>(s));
    if (s == 60) f50.positions_mm[3] += 1000.0;  // marker 1: 1 m in one frame
    send(s50.push, f50);
    protocol::FrameMessage f100 = frame("j100", 4, s, static_cast<double>(s));
    if (s >= 60 && s < 64) f100.positions_mm[3] += 500.0 * static_cast<double>(s - 59);
    send(s100.push, f100);
  }
  protocol::EndOfStreamMessage eos;
  eos.stream = "j50";
  send(s50.push, eos);
  eos.stream = "j100";
  send(s100.push, eos);
  const StreamRun at50 = collect(s50.sub, "j50", 20s);
  ASSERT_EQ(at50.live_frames.size(), 100U);
  EXPECT_EQ(at50.live_frames[60].states[1], protocol::MarkerState::input_rejected);
  EXPECT_EQ(at50.live_frames[61].states[1], protocol::MarkerState::observed);
  ASSERT_TRUE(at50.details);
  EXPECT_EQ((*at50.details)["rejected_samples"]["implausible_jump"], 1) << at50.details->dump();
  const StreamRun at100 = collect(s100.sub, "j100", 20s);
  ASSERT_EQ(at100.live_frames.size(), 100U);
  for (std::size_t s = 60; s < 64; ++s) {
    EXPECT_EQ(at100.live_frames[s].states[1], protocol::MarkerState::input_rejected) << s;
  }
  EXPECT_EQ(at100.live_frames[64].states[1], protocol::MarkerState::observed);
  ASSERT_TRUE(at100.details);
  EXPECT_EQ((*at100.details)["rejected_samples"]["implausible_jump"], 4) << at100.details->dump();
}

// ---- 5-7. single-part input, config checks, CLI limits ----------------------------------------

TEST(Faults, MultipartInputIsMalformedAndTheDaemonGoesOn) {
  Daemon daemon({});
  ASSERT_TRUE(daemon.ok()) << daemon.log();
  Session session(daemon, {"ok/"});
  ASSERT_TRUE(session.connected());
  std::vector<std::byte> bytes;
  ASSERT_TRUE(protocol::encode(protocol::Message(metadata("mp", 3)), bytes).ok());
  session.push.send(zmq::const_buffer(bytes.data(), bytes.size()), zmq::send_flags::sndmore);
  session.push.send(zmq::const_buffer(bytes.data(), bytes.size()), zmq::send_flags::none);
  send(session.push, metadata("ok", 3));
  for (std::uint64_t s = 0; s < 20; ++s)
    send(session.push, frame("ok", 3, s, static_cast<double>(s)));
  protocol::EndOfStreamMessage eos;
  eos.stream = "ok";
  send(session.push, eos);
  const StreamRun got = collect(session.sub, "ok", 20s);
  EXPECT_EQ(got.live, 20U);
  const std::optional<nlohmann::json> status =
      daemon_status(session.push, session.sub, session.controls_sent);
  ASSERT_TRUE(status);
  EXPECT_EQ(count(status, "malformed", "multipart"), 1U);
  EXPECT_EQ((*status)["streams"].size(), 0U) << "the multipart metadata opened a stream";
}

TEST(Faults, CheckConfigRejectsBadEndpointsDuplicateKeysAndPortsInUse) {
  const fs::path dir = scratch_dir("config");
  {
    std::ofstream dup(dir / "dup.json");
    dup << R"({"lag_s": 0.1, "lag_s": 0.2})";
  }
  zmq::context_t context;
  zmq::socket_t taken(context, zmq::socket_type::pull);
  taken.bind("tcp://127.0.0.1:*");
  const std::string in_use = taken.get(zmq::sockopt::last_endpoint);
  struct Case {
    std::vector<std::string> args;
    std::string expect;
  };
  const std::vector<Case> cases = {
      {{"--input", "tcp://127.0.0.1:99999"}, "port"},
      {{"--input", "foo://bar"}, "scheme"},
      {{"--input", "tcp://127.0.0.1"}, "PORT"},
      {{"--config", (dir / "dup.json").string()}, "duplicate key lag_s"},
      {{"--input", in_use, "--output", "tcp://127.0.0.1:*"}, "cannot bind"},
  };
  for (const Case& c : cases) {
    std::vector<std::string> args = c.args;
    args.push_back("--check-config");
    const Finished result = run(MARKERFILLD_PATH, args);
    EXPECT_EQ(result.exit_code, 2) << c.args[1] << ": " << result.err;
    EXPECT_NE(result.err.find(c.expect), std::string::npos) << result.err;
    EXPECT_EQ(std::count(result.err.begin(), result.err.end(), '\n'), 1) << result.err;
  }
  fs::remove_all(dir);
}

TEST(Faults, FillRefusesAnInputTooLargeInsteadOfAborting) {
  const fs::path dir = scratch_dir("fill");
  const fs::path csv = dir / "wide.csv";
  {
    std::ofstream out(csv);
    std::mt19937 rng(1);
    for (int t = 0; t < 3; ++t) {
      for (int c = 0; c < 3 * 8000; ++c) out << (c ? "," : "") << (rng() % 1000);
      out << "\n";
    }
  }
  const Finished fill = run(MARKERFILL_PATH, {"fill", csv.string(), (dir / "o.csv").string()});
  EXPECT_EQ(fill.exit_code, 1) << fill.err;
  EXPECT_NE(fill.err.find("--max-memory-gib"), std::string::npos) << fill.err;
  fs::remove_all(dir);
}

// Issue 19: an input under the size cap that the machine still cannot hold (here: a 256 MiB
// address-space limit, as `prlimit --as`) ends with exit 1 and one line, not std::terminate
// (SIGABRT) from a std::bad_alloc thrown while the fill's other threads run. Skipped in
// sanitizer builds: ASan and TSan reserve terabytes of shadow address space, and a binary
// built with them cannot start under RLIMIT_AS.
TEST(Faults, FillOutOfMemoryUnderAnAddressSpaceLimitIsOneLineAndExit1) {
#if defined(MARKERFILL_SANITIZED)
  GTEST_SKIP() << "sanitizer build: RLIMIT_AS leaves no room for the shadow memory";
#else
  const fs::path dir = scratch_dir("fill-oom");
  const fs::path csv = dir / "wide.csv";
  {
    // 800 markers x 40 frames, one marker missing in half the frames: a pairwise fit of a few
    // D x D = 2400 x 2400 matrices, about 0.8 GiB, under the default 4 GiB cap.
    std::ofstream out(csv);
    std::mt19937 rng(2);
    for (int t = 0; t < 40; ++t) {
      for (int c = 0; c < 3 * 800; ++c) {
        out << (c ? "," : "");
        if (!(c < 3 && t % 2 == 0)) out << (rng() % 1000);
      }
      out << "\n";
    }
  }
  const rlim_t limit = rlim_t{256} << 20;
  for (const std::vector<std::string>& extra :
       {std::vector<std::string>{"-q"}, std::vector<std::string>{"-q", "--method", "subspace"}}) {
    std::vector<std::string> args = {"fill", csv.string(), (dir / "o.csv").string(), "--units",
                                     "mm"};
    args.insert(args.end(), extra.begin(), extra.end());
    const Finished fill = run(MARKERFILL_PATH, args, 60s, limit);
    EXPECT_EQ(fill.exit_code, 1) << fill.err;
    EXPECT_EQ(std::count(fill.err.begin(), fill.err.end(), '\n'), 1) << fill.err;
    EXPECT_NE(fill.err.find("out of memory"), std::string::npos) << fill.err;
    EXPECT_EQ(fill.err.find("terminate"), std::string::npos) << fill.err;
  }
  fs::remove_all(dir);
#endif
}

}  // namespace
}  // namespace markerfill::server::test
